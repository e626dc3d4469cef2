"""Reading a user's file whole, safely: only regular files (a path or symlink to /dev/zero, a
pipe or a folder would read forever or fail obscurely), with every OS error reported as a
DriveFormatError naming the file."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from drive_core.errors import DriveFormatError


def read_file_bytes(path: str | os.PathLike) -> bytes:
    """The whole file at `path`, which must be a regular file: checked before opening (opening
    a pipe would block) and again on the open file (it may have been swapped in between)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise DriveFormatError(path, "not a regular file (a device, pipe or folder)")
        with open(path, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise DriveFormatError(path, "not a regular file (a device, pipe or folder)")
            return f.read()
    except IsADirectoryError:
        raise DriveFormatError(path, "is a folder, not a file") from None
    except (OSError, MemoryError) as exc:
        raise DriveFormatError(path, f"cannot read file: {getattr(exc, 'strerror', None) or exc}") from None

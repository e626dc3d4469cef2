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


def read_referenced_file(document: str | os.PathLike, name: str, what: str, limit: int | None = None) -> bytes:
    """At most `limit` bytes (None: all) of the file `name` that the file `document` refers to (a glTF
    buffer or image, a SOG texture). It must resolve, symlinks followed, to a regular file inside
    `document`'s own folder: no `..`, absolute path, link out of the folder, device or pipe.
    Raises DriveFormatError naming `document` and `what` (e.g. "buffer 0")."""
    document = Path(document)
    shown = name if len(name) <= 80 else name[:77] + "..."
    try:
        folder = document.parent.resolve()
        source = (folder / name).resolve()
        inside, exists, regular = source.is_relative_to(folder), source.exists(), source.is_file()
    except (OSError, ValueError) as exc:  # a name too long for the file system, a NUL byte
        raise DriveFormatError(document, f"{what}: {shown!r} is not a usable file name "
                                         f"({exc.__class__.__name__})") from None
    if not inside:
        raise DriveFormatError(document, f"{what}: {shown!r} lies outside the file's folder")
    if not exists:
        raise DriveFormatError(document, f"{what}: cannot read {shown!r}: no such file")
    if not regular:
        raise DriveFormatError(document, f"{what}: {shown!r} is not a regular file in the file's folder")
    try:
        with open(source, "rb") as f:
            return f.read(-1 if limit is None else limit)
    except (OSError, MemoryError) as exc:
        raise DriveFormatError(document, f"{what}: cannot read {shown!r}: {exc.strerror or exc}") from None

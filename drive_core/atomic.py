"""Atomic writes: output goes to a temporary file beside the target and is renamed over it only
when complete, so a failed or interrupted write never leaves a half-written file."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator

from drive_core.errors import DriveError


@contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside `path` (ending in `suffix`, so tools that pick formats by
    extension still work); on success it replaces `path`. OS errors become DriveError."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
        fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
        os.close(fd)
    except OSError as exc:
        raise DriveError(f"{target}: cannot write: {exc.strerror or exc}") from None
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as exc:
        raise DriveError(f"{target}: cannot write: {exc.strerror or exc}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def write_atomic(path: str | os.PathLike, payloads: Iterable[bytes]) -> None:
    """Write the concatenated `payloads` to `path` atomically (fsynced before the rename)."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            for chunk in payloads:
                f.write(chunk)
            f.flush()
            os.fsync(f.fileno())

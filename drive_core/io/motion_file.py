"""One entry point for motion files: BVH (`drive_core.io.bvh`) or VRM Animation (`drive_core.io.vrma`),
chosen by the file's extension."""

from __future__ import annotations

import os

from drive_core.errors import DriveFormatError
from drive_core.motion import Motion

#: The motion file extensions `read_motion` reads.
MOTION_EXTENSIONS = (".bvh", ".vrma")


def is_motion_file(path: str | os.PathLike) -> bool:
    return os.path.splitext(os.fspath(path))[1].lower() in MOTION_EXTENSIONS


def read_motion(path: str | os.PathLike) -> Motion:
    """The Motion of a .bvh or .vrma file; any other extension raises DriveFormatError."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".bvh":
        from drive_core.io.bvh import read_bvh

        return read_bvh(path)
    if ext == ".vrma":
        from drive_core.io.vrma import read_vrma

        return read_vrma(path)
    raise DriveFormatError(path, f"not a motion file ({ext or 'no extension'}): use {' or '.join(MOTION_EXTENSIONS)}")

"""Reading .npz files whose headers may lie: every member's declared shape is checked against
the bytes the archive holds for it before anything is allocated.

`np.load` trusts an array header: a 1 kB file claiming a (1e11, 4) array allocates 1.6 TB. Here a
member's header must account for exactly its stored size (`ZipInfo.file_size` minus the header),
and that stored size must be reachable from its compressed size (DEFLATE expands at most about
1032:1), so a small file cannot ask for more memory than it could decompress to. Object
(pickled) arrays are refused.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from drive_core.errors import DriveFormatError

#: Largest decompressed/compressed size ratio accepted for a member (DEFLATE's bound is ~1032).
MAX_EXPANSION = 1100
#: Slack for tiny members (headers, scalars), bytes.
EXPANSION_SLACK = 1 << 16


def read_npz(path: str | os.PathLike, names: tuple[str, ...], data: bytes | None = None) -> dict[str, np.ndarray]:
    """The arrays `names` of the .npz at `path` (or of its bytes `data`, already read).
    Missing arrays, bad archives, object arrays and headers that do not match the stored bytes
    raise DriveFormatError naming the file."""
    path = Path(path)
    try:
        source = io.BytesIO(data) if data is not None else open(path, "rb")
    except FileNotFoundError:
        raise DriveFormatError(path, "no such file") from None
    except OSError as exc:
        raise DriveFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    with source:
        try:
            archive = zipfile.ZipFile(source)
        except zipfile.BadZipFile:
            raise DriveFormatError(path, "not an .npz file (not a zip archive)") from None
        except (OSError, EOFError, ValueError, NotImplementedError, zipfile.LargeZipFile) as exc:
            raise DriveFormatError(path, f"not an .npz file: {exc}") from None
        try:
            with archive:
                size = source.seek(0, io.SEEK_END)
                return {name: _read_member(path, archive, name, size) for name in names}
        except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError, NotImplementedError,
                RuntimeError, ValueError) as exc:
            raise DriveFormatError(path, f"damaged .npz file: {exc}") from None

def content_digest(data: bytes) -> str:
    """Hex SHA-256 of `data` (how rig files name the exact skin file they belong to)."""
    return hashlib.sha256(data).hexdigest()


def _read_member(path: Path, archive: zipfile.ZipFile, name: str, archive_size: int) -> np.ndarray:
    """One member `name`.npy of `archive` (a file of `archive_size` bytes), checked first."""
    try:
        info = archive.getinfo(f"{name}.npy")
    except KeyError:
        raise DriveFormatError(path, f"the array {name!r} is missing") from None
    if info.compress_size > archive_size or info.file_size > info.compress_size * MAX_EXPANSION + EXPANSION_SLACK:
        raise DriveFormatError(path, f"array {name!r}: claims {info.file_size} bytes from {info.compress_size} "
                                     f"compressed (damaged or hostile archive)")
    with archive.open(info) as member:
        try:
            version = np.lib.format.read_magic(member)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(member)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(member)
            else:
                raise ValueError(f"unknown .npy version {version}")
        except ValueError as exc:
            raise DriveFormatError(path, f"array {name!r}: bad header: {exc}") from None
        if dtype.hasobject:
            raise DriveFormatError(path, f"array {name!r} holds pickled (object) data, which is never loaded")
        header_bytes = member.tell()  # the decompressed position: just past the header
        count = int(np.prod(shape, dtype=object))
        declared = count * dtype.itemsize
        if declared != info.file_size - header_bytes:
            raise DriveFormatError(path, f"array {name!r}: header declares shape {tuple(shape)} of {dtype} "
                                         f"({declared} bytes) but the file holds {info.file_size - header_bytes}")
        raw = member.read(declared)
    if len(raw) != declared:
        raise DriveFormatError(path, f"array {name!r} is truncated")
    array = np.frombuffer(raw, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C").copy()


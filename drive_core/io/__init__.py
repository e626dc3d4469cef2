"""Reading and writing Gaussian splat files, and sampling meshes into splats.

`load_gaussians` picks the reader from the extension and, for `.ply`, from the header:
PlayCanvas compressed PLY (`chunk` element + `packed_*` vertex properties), a mesh PLY (a
`face` element and no `f_dc`/`scale` properties; sampled like other meshes), else INRIA 3DGS.
"""

from __future__ import annotations

import os

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.compressed_ply import decode_compressed_ply, is_compressed_ply, read_compressed_ply
from drive_core.io.mesh import MESH_EXTENSIONS, MeshSplats, mesh_to_gaussians
from drive_core.io.ply import PlyHeader, decode_inria_ply, read_file_bytes, read_ply, read_ply_header, write_ply
from drive_core.io.splat import read_splat, write_splat

__all__ = [
    "MeshSplats", "load_gaussians", "save_gaussians", "mesh_to_gaussians", "read_ply", "write_ply",
    "read_splat", "write_splat", "read_compressed_ply",
]

_MESH_OPTIONS = ("n_splats", "seed")


def _is_mesh_ply(header: PlyHeader) -> bool:
    vertex = header.element("vertex")
    names = vertex.names if vertex is not None else []
    return header.element("face") is not None and "f_dc_0" not in names and "scale_0" not in names


def load_gaussians(path: str | os.PathLike, **opts) -> Gaussians:
    """Read any supported file as Gaussians.

    opts: `n_splats` and `seed` for meshes (see `mesh_to_gaussians`); splat files ignore them.
    Raises DriveFormatError (naming the file) for unknown extensions and bad files.
    """
    unknown = sorted(set(opts) - set(_MESH_OPTIONS))
    if unknown:
        raise DriveValueError(f"load_gaussians: unknown options {', '.join(unknown)} (known: n_splats, seed)")
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".splat":
        return read_splat(path)
    if ext == ".ply":
        data = read_file_bytes(path)
        header = read_ply_header(data, path)
        if is_compressed_ply(header):
            return decode_compressed_ply(data, header, path)
        if not _is_mesh_ply(header):
            return decode_inria_ply(data, header, path)
    elif ext not in MESH_EXTENSIONS:
        raise DriveFormatError(path, f"unknown file extension {ext!r} (expected .ply, .splat, "
                               f"or a mesh: {', '.join(e for e in MESH_EXTENSIONS if e != '.ply')})")
    return mesh_to_gaussians(path, **opts).gaussians


def save_gaussians(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` as an INRIA PLY (.ply, lossless) or a .splat (SH degree 0 only), atomically."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".ply":
        write_ply(path, g)
    elif ext == ".splat":
        write_splat(path, g)
    else:
        raise DriveFormatError(path, f"cannot save as {ext!r}: use .ply or .splat")

"""Reading and writing Gaussian splat files, and sampling meshes into splats.

`load_gaussians` picks the reader from the extension and, for `.ply`, from the header:
PlayCanvas compressed PLY (`chunk` element + `packed_*` vertex properties), a mesh PLY (a
`face` element and no `f_dc`/`scale` properties; sampled like other meshes), else INRIA 3DGS.
`.spz` is Niantic SPZ; `.sog`, a `meta.json` or a folder holding one is PlayCanvas SOG; a
`.glb`/`.gltf`/`.vrm` with a KHR_gaussian_splatting primitive is read as splats, any other as a
mesh. docs/formats.md lists what each format keeps.
"""

from __future__ import annotations

import os

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.compressed_ply import (decode_compressed_ply, is_compressed_ply, read_compressed_ply,
                                         write_compressed_ply)
from drive_core.io.gltf_document import read_gltf
from drive_core.io.gltf_splats import declares_splats, gaussians_from_document, splat_primitives, write_gltf_splats
from drive_core.io.mesh import MESH_EXTENSIONS, MeshSplats, mesh_to_gaussians
from drive_core.io.ply import PlyHeader, decode_inria_ply, read_file_bytes, read_ply, read_ply_header, write_ply
from drive_core.io.sog import is_sog_folder, read_sog, write_sog
from drive_core.io.splat import read_splat, write_splat
from drive_core.io.spz import read_spz, write_spz

__all__ = [
    "MeshSplats", "load_gaussians", "save_gaussians", "mesh_to_gaussians", "read_ply", "write_ply",
    "read_splat", "write_splat", "read_compressed_ply", "write_compressed_ply", "read_spz", "write_spz", "read_sog",
    "write_sog",
    "SPLAT_EXTENSIONS", "SAVE_EXTENSIONS", "declares_splats",
]

#: Extensions of splat files `load_gaussians` reads (besides meshes and SOG folders).
SPLAT_EXTENSIONS = (".ply", ".splat", ".spz", ".sog", ".glb", ".gltf")
#: Extensions `save_gaussians` writes (".compressed.ply": a name ending so).
SAVE_EXTENSIONS = (".ply", ".compressed.ply", ".splat", ".spz", ".sog", ".glb")
_GLTF_EXTENSIONS = (".glb", ".gltf", ".vrm")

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
    if ext == ".spz":
        return read_spz(path)
    if ext == ".sog" or os.path.basename(os.fspath(path)).lower() == "meta.json" or is_sog_folder(path):
        return read_sog(path)
    if ext in _GLTF_EXTENSIONS and declares_splats(path):
        doc = read_gltf(path)
        if splat_primitives(doc):
            return gaussians_from_document(doc)
    if ext == ".ply":
        data = read_file_bytes(path)
        header = read_ply_header(data, path)
        if is_compressed_ply(header):
            return decode_compressed_ply(data, header, path)
        if not _is_mesh_ply(header):
            return decode_inria_ply(data, header, path)
    elif ext not in MESH_EXTENSIONS:
        raise DriveFormatError(path, f"unknown file extension {ext!r} (expected {', '.join(SPLAT_EXTENSIONS)}, "
                               f"meta.json, or a mesh: {', '.join(e for e in MESH_EXTENSIONS if e != '.ply')})")
    return mesh_to_gaussians(path, **opts).gaussians


def save_gaussians(path: str | os.PathLike, g: Gaussians, spz_version: int = 3) -> None:
    """Write `g` atomically as an INRIA PLY (.ply, lossless), a PlayCanvas compressed PLY (a name
    ending .compressed.ply), a .splat (SH degree 0 only), an SPZ (.spz, of `spz_version`), a
    zipped SOG (.sog) or a KHR_gaussian_splatting GLB (.glb)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if os.fspath(path).lower().endswith(".compressed.ply"):
        write_compressed_ply(path, g)
    elif ext == ".ply":
        write_ply(path, g)
    elif ext == ".splat":
        write_splat(path, g)
    elif ext == ".spz":
        write_spz(path, g, spz_version)
    elif ext == ".sog":
        write_sog(path, g)
    elif ext == ".glb":
        write_gltf_splats(path, g)
    else:
        raise DriveFormatError(path, f"cannot save as {ext!r}: use {', '.join(SAVE_EXTENSIONS)}")

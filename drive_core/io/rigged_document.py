"""The glTF document behind a rigged or mesh file: a .glb/.gltf/.vrm read as it is, an .fbx as
assimp converts it (drive_core.io.fbx)."""

from __future__ import annotations

import os

from drive_core.io.fbx import FBX_EXTENSION, is_fbx_path, read_fbx
from drive_core.io.gltf_document import GltfDocument, read_gltf

#: Extensions whose files `read_document` reads.
DOCUMENT_EXTENSIONS = (".glb", ".gltf", ".vrm", FBX_EXTENSION)


def read_document(path: str | os.PathLike) -> GltfDocument:
    """The file's glTF document, its buffers loaded; DriveFormatError naming `path` on any problem."""
    return read_fbx(path) if is_fbx_path(path) else read_gltf(path)

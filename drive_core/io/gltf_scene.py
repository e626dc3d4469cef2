"""A skinned glTF/GLB/VRM file's surface at the bind pose, as a trimesh Scene with the file's colours.

trimesh places every mesh by its node's transform, which the glTF specification says to ignore
for skinned meshes (an FBX conversion that scales its mesh node by 0.01 comes out 1.7 cm tall),
and cannot read compressed files (meshopt, quantized, Draco). So the vertices are the importer's
(`drive_core.io.gltf`), and each primitive's colour is read from the file's materials by our own
reader (`drive_core.io.gltf_materials`); it rides on its geometry's metadata under METADATA_KEY,
which `mesh_to_gaussians` samples. A primitive with neither a material nor COLOR_0 keeps no
colour (mesh_to_gaussians' grey).
"""

from __future__ import annotations

import warnings

import numpy as np

from drive_core.errors import DriveError, DriveValueError
from drive_core.io.gltf import RiggedMesh
from drive_core.io.gltf_document import GltfDocument
from drive_core.io.gltf_materials import METADATA_KEY, SurfaceColour, primitive_colours
from drive_core.io.rigged_document import read_document


def _file_colours(rigged: RiggedMesh, doc: GltfDocument | None) -> list[SurfaceColour | None]:
    """Per MeshPart, the colour of its primitive in the file (`doc`, read again when None), or None."""
    try:
        doc = read_document(rigged.path) if doc is None else doc
    except DriveError as exc:  # the file changed since it was imported; colours are optional
        warnings.warn(f"{exc}; using a neutral colour", stacklevel=3)
        return [None] * len(rigged.parts)
    return primitive_colours(doc, [(p.mesh, p.primitive, p.vertex_count) for p in rigged.parts])


def bind_pose_scene(rigged: RiggedMesh, matrix: np.ndarray | None = None, doc: GltfDocument | None = None):
    """(trimesh.Scene of the triangle parts at the bind pose, vertices mapped by `matrix` (4, 4),
    default identity; how many parts took the file's colours). `doc` is the document `rigged` was
    imported from, when the caller has it (parsing a large file again takes seconds). Parts are
    added in the importer's order, so the scene's vertices concatenate to `rigged.vertices` minus
    parts without faces."""
    import trimesh

    m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64)
    vertices = rigged.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    scene = trimesh.Scene()
    textured = 0
    for i, (part, colour) in enumerate(zip(rigged.parts, _file_colours(rigged, doc))):
        if part.face_count == 0:
            continue
        faces = rigged.faces[part.face_start:part.face_start + part.face_count] - part.vertex_start
        mesh = trimesh.Trimesh(vertices[part.vertex_start:part.vertex_start + part.vertex_count], faces,
                               process=False, metadata=None if colour is None else {METADATA_KEY: colour})
        scene.add_geometry(mesh, geom_name=f"part{i}", node_name=f"part{i}")
        textured += colour is not None
    if not scene.geometry:
        raise DriveValueError(f"{rigged.path}: the file has no triangles to sample")
    return scene, textured

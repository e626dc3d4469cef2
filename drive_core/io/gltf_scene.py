"""A skinned glTF/GLB/VRM file's surface at the bind pose, as a trimesh Scene with the file's colours.

trimesh places every mesh by its node's transform, which the glTF specification says to ignore
for skinned meshes (an FBX conversion that scales its mesh node by 0.01 comes out 1.7 cm tall).
The importer (`drive_core.io.gltf`) places the vertices correctly; this module pairs its parts
with the visuals trimesh read from the same file. A primitive whose trimesh geometry has the
same vertex count and the same triangles takes that geometry's texture, UVs and material colour
(trimesh ignores KHR_texture_transform, so transformed textures may be off); other primitives,
or all of them when trimesh cannot read the file, keep no visual (mesh_to_gaussians' grey).
"""

from __future__ import annotations

import warnings

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.io.gltf import RiggedMesh

def _file_visuals(rigged: RiggedMesh) -> list:
    """Per MeshPart, the visual of the trimesh geometry holding the same triangles, or None."""
    import trimesh

    try:
        if rigged.path.lower().endswith(".vrm"):  # a GLB that trimesh does not know by its extension
            with open(rigged.path, "rb") as f:
                scene = trimesh.load_scene(f, file_type="glb", process=False)
        else:
            scene = trimesh.load_scene(rigged.path, process=False)
    except Exception as exc:  # trimesh raises anything on files it dislikes; colours are optional
        warnings.warn(f"{rigged.path}: trimesh cannot read the file's materials ({type(exc).__name__}: {exc}); "
                      "using a neutral colour", stacklevel=3)
        return [None] * len(rigged.parts)
    geoms = [g for g in scene.geometry.values() if isinstance(g, trimesh.Trimesh)]
    out = []
    for part in rigged.parts:
        faces = rigged.faces[part.face_start:part.face_start + part.face_count] - part.vertex_start
        match = next((g for g in geoms if len(g.vertices) == part.vertex_count and g.faces.shape == faces.shape
                      and np.array_equal(g.faces, faces)), None)
        out.append(None if match is None else match.visual)
    return out


def bind_pose_scene(rigged: RiggedMesh, matrix: np.ndarray | None = None):
    """(trimesh.Scene of the triangle parts at the bind pose, vertices mapped by `matrix` (4, 4),
    default identity; how many parts took the file's colours). Parts are added in the importer's
    order, so the scene's vertices concatenate to `rigged.vertices` minus parts without faces."""
    import trimesh

    m = np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64)
    vertices = rigged.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    scene = trimesh.Scene()
    textured = 0
    for i, (part, visual) in enumerate(zip(rigged.parts, _file_visuals(rigged))):
        if part.face_count == 0:
            continue
        faces = rigged.faces[part.face_start:part.face_start + part.face_count] - part.vertex_start
        mesh = trimesh.Trimesh(vertices[part.vertex_start:part.vertex_start + part.vertex_count], faces,
                               visual=None if visual is None else visual.copy(), process=False)
        scene.add_geometry(mesh, geom_name=f"part{i}", node_name=f"part{i}")
        textured += visual is not None
    if not scene.geometry:
        raise DriveValueError(f"{rigged.path}: the file has no triangles to sample")
    return scene, textured

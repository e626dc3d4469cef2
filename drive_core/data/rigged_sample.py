"""A training sample from a rigged file: Gaussian discs on its surface carrying the file's
skeleton and skin weights, in the normalised frame (+Y up, facing +Z, the file's units).

The surface is sampled by `mesh_to_gaussians` from the imported vertices turned by
`RiggedMesh.facing_matrix`. Colours: the same file is also loaded with trimesh, and a
primitive whose trimesh geometry has the same vertex count and the same triangles takes that
geometry's texture, UVs and material colour (trimesh ignores KHR_texture_transform, so
transformed textures may be off); other primitives, or all of them when trimesh cannot read the
file, get mesh_to_gaussians' neutral light grey. A splat's weights are its triangle's corner
weights blended by its barycentric coordinates, cut to the top 4 and renormalised.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.gltf import RiggedMesh, load_rigged
from drive_core.io.mesh import mesh_to_gaussians
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton
from drive_core.sparse_weights import barycentric_rows


@dataclass(frozen=True)
class RiggedSample:
    """gaussians: N discs; skeleton: the file's joints; skin: weights over gaussians.means;
    all in the normalised frame. facing_matrix: (4, 4) file -> normalised (apply its inverse
    to go back to file coordinates). textured_parts: how many primitives took the file's colours."""

    gaussians: Gaussians
    skeleton: Skeleton
    skin: SkinWeights
    source: str
    facing_matrix: np.ndarray
    textured_parts: int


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


def rigged_sample(source: str | os.PathLike | RiggedMesh, n_splats: int = 100_000,
                  seed: int | np.random.Generator = 0) -> RiggedSample:
    """Gaussians, skeleton and weights of a skinned glTF/GLB/VRM file (or an already loaded
    RiggedMesh) in the normalised frame. The same seed gives the same bytes."""
    import trimesh

    rigged = source if isinstance(source, RiggedMesh) else load_rigged(source)
    facing = rigged.facing_matrix.astype(np.float64)
    vertices = rigged.vertices.astype(np.float64) @ facing[:3, :3].T + facing[:3, 3]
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
    splats = mesh_to_gaussians(scene, n_splats=n_splats, seed=seed)
    if not np.allclose(splats.vertices[splats.faces], vertices[rigged.faces], atol=1e-5 * float(np.ptp(vertices))):
        raise DriveValueError(f"{rigged.path}: sampled triangles do not line up with the imported faces")
    index, weights = barycentric_rows(rigged.skin.joint_index, rigged.skin.joint_weight,
                                      rigged.faces[splats.face_index], splats.barycentric, len(rigged.skeleton))
    means = splats.gaussians.means
    return RiggedSample(
        gaussians=splats.gaussians, skeleton=rigged.skeleton.transformed(facing),
        skin=SkinWeights(means, index, weights), source=rigged.path,
        facing_matrix=rigged.facing_matrix, textured_parts=textured)

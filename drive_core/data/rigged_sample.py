"""A training sample from a rigged file: Gaussian discs on its surface carrying the file's
skeleton and skin weights, in the normalised frame (+Y up, facing +Z, the file's units).

The surface is sampled by `mesh_to_gaussians` from the imported vertices turned by
`RiggedMesh.facing_matrix`, coloured from the file's materials as `drive_core.io.gltf_scene`
describes (`drive_core.io.gltf_materials`: base colour factor, texture, COLOR_0). A splat's
weights are its triangle's corner weights blended by its barycentric coordinates, cut to the
top 4 and renormalised.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.gltf import RiggedMesh, rigged_from_document
from drive_core.io.gltf_scene import bind_pose_scene
from drive_core.io.rigged_document import read_document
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


def rigged_sample(source: str | os.PathLike | RiggedMesh, n_splats: int = 100_000,
                  seed: int | np.random.Generator = 0) -> RiggedSample:
    """Gaussians, skeleton and weights of a skinned glTF/GLB/VRM file (or an already loaded
    RiggedMesh) in the normalised frame. The same seed gives the same bytes."""

    doc = None if isinstance(source, RiggedMesh) else read_document(source)
    rigged = source if doc is None else rigged_from_document(doc)
    facing = rigged.facing_matrix.astype(np.float64)
    vertices = rigged.vertices.astype(np.float64) @ facing[:3, :3].T + facing[:3, 3]
    scene, textured = bind_pose_scene(rigged, facing, doc)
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

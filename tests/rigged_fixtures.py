"""A small rigged synthetic character on disk for the animate and export tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drive_core.data.synthetic import generate_character
from drive_core.io import save_gaussians
from drive_core.resources import asset_path
from drive_core.rig import Rig, SkinWeights, write_rig

WALK = asset_path("motions", "walk.bvh")


@dataclass(frozen=True)
class RiggedFiles:
    """splats + splat_rig: 2,000 splats and their rig; mesh + mesh_rig: the character's body mesh
    as OBJ (referenced vertices only: trimesh drops the others) and its per-vertex rig."""

    character: object
    splats: Path
    splat_rig: Path
    mesh: Path
    mesh_rig: Path


def write_rigged_character(folder: Path, seed: int = 0, n_splats: int = 2000) -> RiggedFiles:
    import trimesh

    c = generate_character(seed, n_splats=n_splats)
    splats, splat_rig = folder / "char.ply", folder / "char.rig.json"
    save_gaussians(splats, c.gaussians)
    write_rig(splat_rig, Rig(c.skeleton, c.skin, splats.name))
    used = np.unique(c.mesh_faces)
    remap = np.full(len(c.mesh_vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    mesh, mesh_rig = folder / "body.obj", folder / "body.rig.json"
    trimesh.Trimesh(c.mesh_vertices[used], remap[c.mesh_faces], process=False).export(mesh)
    s = c.mesh_skin
    write_rig(mesh_rig, Rig(c.skeleton, SkinWeights(s.points[used], s.joint_index[used], s.joint_weight[used]),
                            mesh.name))
    return RiggedFiles(c, splats, splat_rig, mesh, mesh_rig)

"""`drive export`: a rigged character (and a clip) to GLB, VRM, BVH or a sequence of posed PLY files.

Inputs are splat files (skinned per splat) or meshes (skinned per vertex: the rig's skin points
are the mesh's vertices in file order, as `drive_core.io.mesh` concatenates a scene's parts).
Everything is turned from the file's `up` axis to +Y up, as glTF and the retargeter expect; a
VRM is also turned about +Y to face +Z (`drive_core.io.humanoid.facing_matrix` of the rig's
body joints), as VRM 1.0 requires. Clips are any motion file `read_motion` reads (BVH, VRMA).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from drive_core.workflows.character import (clip_for_rig, is_mesh_file, load_character, require_rig, rig_automatically,
                                       skin_for, turned_springs)
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.rig import SkinWeights, read_rig
from drive_core.skeleton import Skeleton
from drive_core.spring_params import default_params
from drive_core.animation.colliders import body_colliders
from drive_core.animation.lbs import skin_gaussians
from drive_core.animation.springs import SpringRig
from drive_core.axes import up_axis_matrix
from drive_core.io import save_gaussians
from drive_core.io.bvh import write_bvh
from drive_core.io.gltf_export import write_rigged_glb
from drive_core.io.humanoid import facing_matrix
from drive_core.io.vrm_export import SpringChain, SpringCollider, VrmMeta, humanoid_bones, mesh_parts, write_vrm
from drive_core.io.mesh import mesh_to_gaussians
from drive_core.pose import skinning_matrices
from drive_core.progress import Progress


def load_skinned_mesh(path: str | os.PathLike, rig_path: str | os.PathLike | None, up: str = "+Y"
                      ) -> tuple[np.ndarray, np.ndarray, Skeleton, SkinWeights, dict]:
    """(vertices (V, 3) float32, faces (F, 3) int64, skeleton, skin, spring settings) of a mesh and
    its rig, +Y up."""

    m = up_axis_matrix(up)
    if rig_path is None:
        sampled = mesh_to_gaussians(path)
        vertices = (sampled.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
        rig = rig_automatically(sampled.gaussians.transformed(m), path, skin_points=vertices)
        return vertices, sampled.faces, rig.skeleton, rig.skin, {}
    rig = read_rig(rig_path)
    sampled = mesh_to_gaussians(path, n_splats=1)
    skin = skin_for(rig, rig_path, len(sampled.vertices), "mesh vertices")
    vertices = (sampled.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
    return vertices, sampled.faces, rig.skeleton.transformed(m), skin, turned_springs(rig.springs, m)


def export_glb(input_path: str | os.PathLike, rig_path: str | os.PathLike | None, output: str | os.PathLike,
               motion_path: str | os.PathLike | None = None, up: str = "+Y") -> dict:
    """Write the rigged character (splats or mesh) and, with `motion_path`, the retargeted clip as
    a GLB. Returns a summary {"kind": "splats" or "mesh vertices", "count", "joints", "frames"}."""

    if is_mesh_file(input_path):
        vertices, faces, skeleton, skin, springs = load_skinned_mesh(input_path, rig_path, up)
        gaussians, mesh, kind, count = None, (vertices, faces), "mesh vertices", len(vertices)
    else:
        character = load_character(input_path, rig_path, up)
        skeleton, skin, springs = character.skeleton, character.skin, character.springs
        gaussians, mesh, kind, count = character.gaussians, None, "splats", len(character.gaussians)
    motion = (clip_for_rig(skeleton, motion_path, points=skin.points, springs=springs)
              if motion_path is not None else None)
    write_rigged_glb(output, skeleton, skin, gaussians=gaussians, mesh=mesh, motion=motion)
    return {"kind": kind, "count": count, "joints": len(skeleton), "frames": motion.frame_count if motion else 0}


def _vrm_springs(skeleton: Skeleton, springs: dict, points: np.ndarray) -> tuple[list[SpringChain], list[SpringCollider]]:
    """The rig's spring chains (settings as the simulation picks them: the chain's own, else its
    group's defaults) and its body colliders fitted to `points` (N, 3), for VRMC_springBone."""
    colliders = body_colliders(skeleton, points)
    rig = SpringRig(skeleton, springs, colliders)
    slot = {int(j): s for s, j in enumerate(rig.joints)}
    rest = skeleton.positions.astype(np.float64)
    chains = [SpringChain(skeleton.names[c.joints[0]], c.joints,
                          springs.get(skeleton.names[c.joints[0]], springs.get(c.group, default_params(c.group))),
                          rig.rest_tails[slot[c.joints[-1]]] - rest[c.joints[-1]]) for c in rig.chains]
    return chains, [SpringCollider(c.joint, c.start, c.end, c.radius) for c in colliders]


def export_vrm(input_path: str | os.PathLike, rig_path: str | os.PathLike | None, output: str | os.PathLike,
               meta: VrmMeta | None = None, up: str = "+Y") -> dict:
    """Write the rigged mesh as a VRM 1.0 file (`drive_core.io.vrm_export`): humanoid bones,
    spring chains with body colliders, the file's materials; +Y up, facing +Z. meta: default
    named after the input file. Returns {"vertices", "joints", "bones", "springs", "colliders",
    "facing"} (facing: how the facing was found)."""

    if not is_mesh_file(input_path):
        raise DriveFormatError(input_path, "VRM export takes a mesh (.glb .vrm .obj ...), not splats")
    vertices, faces, skeleton, skin, springs = load_skinned_mesh(input_path, rig_path, up)
    turn, rule = facing_matrix(skeleton.names, skeleton.positions, None)
    vertices = (vertices.astype(np.float64) @ turn[:3, :3].T).astype(np.float32)
    skeleton, springs = skeleton.transformed(turn), turned_springs(springs, turn)
    skin = SkinWeights(vertices, skin.joint_index, skin.joint_weight)
    meta = meta or VrmMeta(name=Path(input_path).stem)
    try:
        chains, colliders = _vrm_springs(skeleton, springs, vertices)
        parts = mesh_parts(input_path, len(vertices), len(faces))
        write_vrm(output, vertices, faces, skeleton, skin, meta, parts, chains, colliders)
    except DriveValueError as exc:
        raise DriveFormatError(rig_path or input_path, f"cannot export as VRM: {exc}") from None
    return {"vertices": len(vertices), "joints": len(skeleton), "bones": len(humanoid_bones(skeleton)),
            "springs": len(chains), "colliders": len(colliders), "facing": rule}


def export_bvh(rig_path: str | os.PathLike | None, motion_path: str | os.PathLike, output: str | os.PathLike,
               fps: float | None = None, in_place: bool = False) -> int:
    """Write the clip retargeted onto the rig's skeleton (rig file coordinates must be +Y up) as
    BVH. Returns the frame count."""

    rig = require_rig(rig_path)
    points = rig.skin.points if rig.skin is not None else None
    motion = clip_for_rig(rig.skeleton, motion_path, fps=fps, in_place=in_place, points=points, springs=rig.springs)
    write_bvh(output, motion)
    return motion.frame_count


def export_ply_sequence(input_path: str | os.PathLike, rig_path: str | os.PathLike | None,
                        motion_path: str | os.PathLike, out_dir: str | os.PathLike, fps: float | None = None,
                        up: str = "+Y", in_place: bool = False, progress: bool = True) -> int:
    """Write OUT/frame_0000.ply ...: the splats posed by each frame of the retargeted clip
    (`lbs.skin_gaussians`), +Y up. Returns the frame count."""

    character = load_character(input_path, rig_path, up)
    motion = clip_for_rig(character.skeleton, motion_path, fps=fps, in_place=in_place, points=character.skin.points,
                          springs=character.springs)
    bones = skinning_matrices(motion, character.skeleton)
    out_dir = Path(out_dir)
    with Progress(len(bones), "Posing frames", enabled=progress) as bar:
        for f, matrices in enumerate(bones):
            posed = skin_gaussians(character.gaussians, matrices, character.skin.joint_index,
                                   character.skin.joint_weight)
            save_gaussians(out_dir / f"frame_{f:04d}.ply", posed)
            bar.advance()
    return len(bones)

"""Posing a rig: its skeleton as a Motion's joint hierarchy, and skinning matrices.

A rig's joints carry only rest positions, so every joint's rest orientation is the world frame:
a local rotation of identity leaves the joint at rest, and a pose is a Motion over the rig's
joints whose offsets are the rest bone vectors. The skinning matrix of joint j in frame t maps
a rest-pose point to its posed position, `global_t[j] · T(-rest[j])`; the renderer's LBS hook
and `lbs.py` blend four of them per splat.
"""

from __future__ import annotations

import numpy as np

from drive_core.motion import Motion
from drive_core.errors import DriveValueError
from drive_core.skeleton import Skeleton


def rest_offsets(skeleton: Skeleton) -> np.ndarray:
    """(J, 3) float32 offsets from each joint's parent (the root's: its rest position)."""
    pos = skeleton.positions.astype(np.float64)
    parent_pos = np.where(skeleton.parents[:, None] >= 0, pos[np.maximum(skeleton.parents, 0)], 0.0)
    return (pos - parent_pos).astype(np.float32)


def skeleton_motion(skeleton: Skeleton, rotations: np.ndarray | None = None,
                    root_translation: np.ndarray | None = None, fps: float = 30.0) -> Motion:
    """A Motion over the rig's joints. rotations: (T, J, 4) wxyz local rotations relative to the
    rest pose (default: one frame at rest); root_translation: (T, 3) (default: the rest root)."""
    if skeleton.parents[0] != -1 or (skeleton.parents[1:] < 0).any():
        raise DriveValueError("posing needs a single-rooted skeleton with the root first")
    j = len(skeleton)
    if rotations is None:
        rotations = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (1, j, 1))
    rotations = np.asarray(rotations, dtype=np.float32)
    if root_translation is None:
        root_translation = np.repeat(skeleton.positions[:1], len(rotations), axis=0)
    return Motion(skeleton.names, skeleton.parents, rest_offsets(skeleton), rotations,
                  np.asarray(root_translation, dtype=np.float32), fps)


def skinning_matrices(motion: Motion, skeleton: Skeleton, frames=None) -> np.ndarray:
    """(F, J, 4, 4) float32 matrices taking rest-pose points to posed ones, for a Motion over the
    rig's joints (same order as `skeleton`)."""
    if motion.joint_names != skeleton.names:
        raise DriveValueError("the motion's joints are not the rig's joints (retarget it first)")
    globals_ = motion.global_transforms(frames).astype(np.float64)
    inverse_rest = np.tile(np.eye(4), (len(skeleton), 1, 1))
    inverse_rest[:, :3, 3] = -skeleton.positions
    return (globals_ @ inverse_rest).astype(np.float32)


def skinning_matrices_in_frame(matrices: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Skinning matrices (..., 4, 4) of a rig whose points were moved by `frame` (4, 4), e.g. a
    viewer's orientation fix applied to the splats but not to the rig: F · M · F⁻¹, float32."""
    f = np.asarray(frame, dtype=np.float64)
    return (f @ np.asarray(matrices, dtype=np.float64) @ np.linalg.inv(f)).astype(np.float32)


def blend_dense(vertices: np.ndarray, weights: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """Linear blend skinning with dense weights: vertices (V, 3), weights (V, J) over bones
    (J, 4, 4) (column vectors) -> (V, 3) float64, (Σ_j w_vj M_j) v."""
    blend = np.einsum("vj,jab->vab", np.asarray(weights, np.float64), np.asarray(bones, np.float64))
    return np.einsum("vab,vb->va", blend[:, :3, :3], np.asarray(vertices, np.float64)) + blend[:, :3, 3]


def blend_matrices(bones: np.ndarray, joint_index: np.ndarray, joint_weight: np.ndarray) -> np.ndarray:
    """A = Σ_k w_k M_k per splat: bones (B, 4, 4), joint_index/joint_weight (N, 4) -> (N, 4, 4)."""
    return np.einsum("nk,nkij->nij", joint_weight.astype(np.float64), bones.astype(np.float64)[joint_index])

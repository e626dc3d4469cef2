"""Animal ears on the head (J_Opt_{L,R}_{Cat,Fox,Rabbit}Ear{depth}_01, from J_Bip_C_Head) and
tails at the back of the hips (J_Opt_C_{Cat,Fox}Tail{depth}_01, from J_Bip_C_Hips)."""

from __future__ import annotations

import numpy as np

from drive_core.data.anatomy import Anatomy
from drive_core.data.chains import (Chain, Part, along_weights, arc_length, chain_joint_params, merge_parts,
                                    sample_polyline, tube)
from drive_core.data.hair import CAP_GAP

EAR_KINDS = ("cat", "fox", "rabbit")
TAIL_KINDS = ("cat", "fox")
SIDES = 8

# kind -> (height range, half-width range, joints) of an ear, metres
_EARS = {"cat": ((0.05, 0.08), (0.025, 0.035), 2), "fox": ((0.08, 0.11), (0.03, 0.04), 2),
         "rabbit": ((0.15, 0.22), (0.018, 0.026), 3)}


def _inner_faces(rows: int, front: np.ndarray) -> np.ndarray:
    """(F,) bool: faces of a tube grid (rows x SIDES, see chains.tube) on the side where
    front (SIDES,) is set, away from the tip."""
    r, k = np.meshgrid(np.arange(rows - 1), np.arange(SIDES), indexing="ij")
    inner = (front[k] & (r < 0.8 * (rows - 1))).ravel()
    return np.concatenate([inner, inner])


def build_ears(anat: Anatomy, kind: str, rng: np.random.Generator, rgb, inner_rgb, budget: int) -> Part | None:
    """Two ears of `kind` (EAR_KINDS) on top of the hair, or None when `budget` is too small."""
    height_range, width_range, joints = _EARS[kind]
    if 2 * joints > budget:
        return None
    height, width = rng.uniform(*height_range), rng.uniform(*width_range)
    elevation, spread = rng.uniform(0.85, 1.15), rng.uniform(0.9, 1.3)
    tilt = rng.uniform(0.1, 0.4)
    parts = []
    for side, sign in (("L", 1.0), ("R", -1.0)):
        theta = (sign * spread) % (2 * np.pi)
        base = anat.head.point(elevation, theta, CAP_GAP - 0.004)
        up = base - anat.head_center
        up /= np.linalg.norm(up)
        up = up + np.array([sign * tilt, 0.3, 0.0])
        up /= np.linalg.norm(up)
        t = np.linspace(0.0, 1.0, 12)
        points = base + np.outer(t * height, up)
        half = width * (1 - t) ** (0.8 if kind == "rabbit" else 1.2) + 0.002
        forward = np.tile([0.0, 0.0, 1.0], (len(t), 1))
        vertices, faces = tube(points, forward, half, 0.3 * half + 0.003, sides=SIDES)
        a = np.linspace(0, 2 * np.pi, SIDES, endpoint=False)
        face_rgb = np.where(_inner_faces(len(t), np.sin(a) > 0.3)[:, None], inner_rgb, rgb)
        s = arc_length(points)
        params = chain_joint_params(float(s[-1]), joints)
        word = kind.capitalize()
        names = tuple(f"J_Opt_{side}_{word}Ear{d + 1}_01" for d in range(joints))
        parts.append(Part("ear", vertices, faces, face_rgb, names, along_weights(np.repeat(s, SIDES), params),
                          (Chain(names, "J_Bip_C_Head", sample_polyline(points, params), "accessory"),)))
    return merge_parts(f"ears_{kind}", parts)


def build_tail(anat: Anatomy, kind: str, rng: np.random.Generator, rgb, tip_rgb, budget: int) -> Part | None:
    """A tail of `kind` (TAIL_KINDS) curving back from the hips, or None when `budget` is too small."""
    joints = int(rng.integers(4, 7)) if kind == "cat" else int(rng.integers(3, 6))
    joints = min(joints, budget)
    if joints < 2:
        return None
    scale = anat.height / 1.6
    length = rng.uniform(0.4, 0.6) * scale if kind == "cat" else rng.uniform(0.35, 0.55) * scale
    radius = rng.uniform(0.012, 0.018) if kind == "cat" else rng.uniform(0.045, 0.07)
    y0 = anat.j("C_Hips")[1] + rng.uniform(0.0, 0.05)
    root = np.array([0.0, y0, float(anat.trunk.back_at(y0, 0.0)) + 0.005])
    start, bend = rng.uniform(-1.1, -0.5), rng.uniform(1.5, 3.0) / length
    n = max(8, int(np.ceil(length / 0.01)) + 1)
    s = np.linspace(0.0, length, n)
    angle = start + bend * s ** 1.3 / length ** 0.3  # below the horizontal, turning upwards
    step = np.stack([np.zeros(n), np.sin(angle), -np.cos(angle)], axis=1) * (length / (n - 1))
    points = root + np.concatenate([[np.zeros(3)], np.cumsum(step[1:], axis=0)])
    t = s / length
    if kind == "fox":
        profile = radius * np.sin(np.pi * (0.12 + 0.85 * t)) ** 0.6 + 0.008
    else:
        profile = radius * (1 - 0.5 * t) + 0.002
    back = anat.trunk.back_at(points[:, 1], points[:, 0]) - profile - 0.01
    points[:, 2] = np.where((t > 0.15) & np.isfinite(back), np.minimum(points[:, 2], back), points[:, 2])
    side = np.tile([1.0, 0.0, 0.0], (n, 1))
    vertices, faces = tube(points, side, profile, profile, sides=SIDES)
    rows = np.arange(n - 1).repeat(SIDES)
    tip = np.concatenate([rows, rows]) >= (0.8 if kind == "fox" else 0.95) * (n - 1)
    face_rgb = np.where(tip[:, None], tip_rgb, rgb)
    arc = arc_length(points)
    params = chain_joint_params(float(arc[-1]), joints)
    word = kind.capitalize()
    names = tuple(f"J_Opt_C_{word}Tail{d + 1}_01" for d in range(joints))
    return Part(f"tail_{kind}", vertices, faces, face_rgb, names, along_weights(np.repeat(arc, SIDES), params),
                (Chain(names, "J_Bip_C_Hips", sample_polyline(points, params), "accessory"),))

"""Body colliders for spring bones: capsules along the limbs and torso, a sphere for the head.

A collider is attached to one body joint and given by two points in that joint's frame (the
rig's rest orientations are the world frame, so a point's local coordinates are its rest
position minus the joint's rest position); a sphere is a capsule whose two points coincide.

Radii rule: each collider's radius is a fixed fraction of the rig's height H (the vertical
extent of its body joints, HeadTop to toes), see `RADIUS_OF_HEIGHT`; the head sphere's is
`HEAD_RADIUS` times the Head→HeadTop length. Given `points` (rest-pose splat centres or mesh
vertices of the body), each point is assigned to the nearest collider axis and the radius
becomes the median distance of its points, clamped to [0.5, 1.5] times the rule's radius (so a
few clothing or floater points cannot blow a limb up); only points beside a capsule's axis
(not beyond its ends, where hands and feet are) count for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.skeleton import Skeleton

#: (name, joint the collider moves with, start joint, end joint, radius / rig height).
RADIUS_OF_HEIGHT: tuple[tuple[str, str, str, str, float], ...] = (
    ("hips", "J_Bip_C_Hips", "J_Bip_L_UpperLeg", "J_Bip_R_UpperLeg", 0.052),
    ("spine", "J_Bip_C_Spine", "J_Bip_C_Spine", "J_Bip_C_Chest", 0.045),
    ("chest", "J_Bip_C_Chest", "J_Bip_C_Chest", "J_Bip_C_UpperChest", 0.062),
    ("upper_chest", "J_Bip_C_UpperChest", "J_Bip_C_UpperChest", "J_Bip_C_Neck", 0.055),
    *((f"{s}_upper_leg", f"J_Bip_{s}_UpperLeg", f"J_Bip_{s}_UpperLeg", f"J_Bip_{s}_LowerLeg", 0.038) for s in "LR"),
    *((f"{s}_lower_leg", f"J_Bip_{s}_LowerLeg", f"J_Bip_{s}_LowerLeg", f"J_Bip_{s}_Foot", 0.024) for s in "LR"),
    *((f"{s}_upper_arm", f"J_Bip_{s}_UpperArm", f"J_Bip_{s}_UpperArm", f"J_Bip_{s}_LowerArm", 0.024) for s in "LR"),
    *((f"{s}_lower_arm", f"J_Bip_{s}_LowerArm", f"J_Bip_{s}_LowerArm", f"J_Bip_{s}_Hand", 0.017) for s in "LR"),
)
#: Head sphere radius / Head→HeadTop length; its centre is halfway between the two.
HEAD_RADIUS = 0.65
#: Fitted radii stay within these multiples of the rule's radius.
FIT_CLAMP = (0.5, 1.5)


@dataclass(frozen=True, eq=False)
class Capsule:
    """name: what it covers. joint: index of the body joint it moves with. start, end: (3,)
    float32 points in that joint's frame (equal for a sphere). radius: metres."""

    name: str
    joint: int
    start: np.ndarray
    end: np.ndarray
    radius: float

    def __post_init__(self):
        for field in ("start", "end"):
            value = np.array(getattr(self, field), dtype=np.float32)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise DriveValueError(f"Capsule.{field} must be a finite (3,) point")
            value.setflags(write=False)
            object.__setattr__(self, field, value)
        if not np.isfinite(self.radius) or self.radius <= 0:
            raise DriveValueError(f"Capsule.radius must be positive, got {self.radius}")
        object.__setattr__(self, "radius", float(self.radius))


def rig_height(skeleton: Skeleton) -> float:
    """Vertical extent (metres) of the body joints (all joints if none is in group body)."""
    body = skeleton.group_mask("body")
    y = skeleton.positions[body if body.any() else slice(None), 1].astype(np.float64)
    return float(np.ptp(y))


def body_colliders(skeleton: Skeleton, points: np.ndarray | None = None) -> tuple[Capsule, ...]:
    """Capsules for hips, spine/chest, legs and arms and a head sphere, for the VRoid body joints
    the rig has (a collider whose joints are missing is left out). points: optional (N, 3)
    rest-pose body points to fit the radii to (see the module docstring)."""
    index = {name: i for i, name in enumerate(skeleton.names)}
    height = rig_height(skeleton)
    if height <= 0:
        raise DriveValueError("the rig's body joints have no vertical extent to size colliders from")
    rest = skeleton.positions.astype(np.float64)
    found = []  # (name, joint, start world, end world, rule radius)
    for name, joint, a, b, share in RADIUS_OF_HEIGHT:
        if joint in index and a in index and b in index:
            found.append((name, index[joint], rest[index[a]], rest[index[b]], share * height))
    head, top = index.get("J_Bip_C_Head"), index.get("J_Bip_C_HeadTop_End")
    if head is not None and top is not None:
        centre = 0.5 * (rest[head] + rest[top])
        found.append(("head", head, centre, centre, HEAD_RADIUS * float(np.linalg.norm(rest[top] - rest[head]))))
    radii = np.array([f[4] for f in found])
    if points is not None and found:
        radii = _fitted(np.asarray(points, dtype=np.float64), np.array([f[2] for f in found]),
                        np.array([f[3] for f in found]), radii)
    return tuple(Capsule(name, joint, a - rest[joint], b - rest[joint], float(r))
                 for (name, joint, a, b, _), r in zip(found, radii))


def segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from points x (..., 3) to segments a..b (..., 3) (broadcast), and the segment
    parameter (...) of the closest points (0 at a, 1 at b)."""
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-18)
    t = np.clip(np.sum((x - a) * ab, axis=-1) / denom, 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * ab), axis=-1), t


def _segment_distances(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`segment_distance` of every point x (N, 3) to every segment a..b (C, 3), as (N, C) distances
    and parameters, from (N, C) dot products alone (no (N, C, 3) offsets): |x - a - t·ab|² =
    |x - a|² - 2t (x - a)·ab + t² |ab|²."""
    ab = b - a
    length2 = np.einsum("cd,cd->c", ab, ab)
    along = x @ ab.T - np.einsum("cd,cd->c", a, ab)                                  # (x - a)·ab
    t = np.clip(along / np.maximum(length2, 1e-18), 0.0, 1.0)
    to_start2 = np.einsum("nd,nd->n", x, x)[:, None] - 2.0 * (x @ a.T) + np.einsum("cd,cd->c", a, a)
    return np.sqrt(np.maximum(to_start2 - 2.0 * t * along + t * t * length2, 0.0)), t


def _fitted(points: np.ndarray, starts: np.ndarray, ends: np.ndarray, rule: np.ndarray) -> np.ndarray:
    """(C,) radii: median distance of the points (N, 3) nearest each axis (C, 3)..(C, 3), within
    FIT_CLAMP of the rule radii (C,); an axis no point is nearest to keeps its rule radius."""
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise DriveValueError(f"points must be finite (N, 3), got {points.shape}")
    dist, t = _segment_distances(points, starts, ends)  # (N, C)
    nearest = np.argmin(dist, axis=1)
    beside = (t > 0) & (t < 1) | (np.linalg.norm(ends - starts, axis=1) < 1e-9)[None]  # (N, C)
    out = rule.copy()
    for c in range(len(rule)):
        mine = dist[(nearest == c) & beside[:, c], c]
        if len(mine):
            out[c] = np.clip(np.median(mine), FIT_CLAMP[0] * rule[c], FIT_CLAMP[1] * rule[c])
    return out

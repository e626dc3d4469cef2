"""Geometry after learning: body joints that GSDiff places outside the character are pulled into
its local cross-section.

A joint is INSIDE the cloud when, of 14 rays from it (the 6 axis directions and the 8 cube
diagonals), at least INSIDE_MIN_HITS pass within INSIDE_RADIUS of a Gaussian mean before
INSIDE_REACH (both fractions of the character's height H): a joint in a limb misses only along
the limb's two directions, one outside the surface sees the body in few directions.

`pull_inside` takes each core body joint (not the *_End tips, which sit on the surface) that is
not inside and moves it to the first of these places that is inside: the mean of the Gaussians
in the cross-section across its bone (parent to child; those within SLAB of the plane and RING
of the joint), the means of the parts of that section nearest the joint (`section_centres`; its
place along the limb stays), the means of the parts of the surface nearest it
(`surface_centres`). When none is inside it goes to the section's mean, and with fewer than
MIN_SECTION Gaussians in the section it stays. Joints inside are not moved.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, CORE_BODY_JOINTS

INSIDE_RADIUS = 0.01
INSIDE_REACH = 0.25
INSIDE_MIN_HITS = 12
#: The cross-section of a joint outside: half-thickness and radius (fractions of H), fewest Gaussians.
SLAB = 0.01
RING = 0.15
MIN_SECTION = 8
#: Radii (fractions of H) of the parts of a cross-section around its point nearest the joint that
#: `section_centres` offers after the whole section's mean, widest first.
PART_RINGS = (0.06, 0.03)
#: `pull_inside` tests and moves against at most this many of the means (a seeded subset): the
#: test agreed with the full cloud on 96% of the joints of one 100k character, in a quarter of the time.
PULL_POINTS = 30_000


def ray_directions() -> np.ndarray:
    """(14, 3) float64 unit vectors: the 6 axis directions, then the 8 cube-corner diagonals."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    corners = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)], dtype=np.float64)
    return np.concatenate([axes, corners / np.sqrt(3.0)])


def ray_hits(joint: np.ndarray, points: np.ndarray, radius: float, reach: float) -> np.ndarray:
    """(14,) bool: which rays from `joint` (3,) pass within `radius` of one of `points` (M, 3)
    at a distance along the ray in (0, reach]."""
    v = points - joint
    t = v @ ray_directions().T                                  # (M, 14) along each ray
    perp2 = np.einsum("md,md->m", v, v)[:, None] - t * t        # (M, 14) squared distance to it
    return ((t > 0) & (t <= reach) & (perp2 <= radius * radius)).any(axis=0)


def inside_mask(joints: np.ndarray, points: np.ndarray, height: float, radius: float = INSIDE_RADIUS,
                reach: float = INSIDE_REACH, min_hits: int = INSIDE_MIN_HITS,
                tree: cKDTree | None = None) -> np.ndarray:
    """joints (J, 3), Gaussian means (N, 3), character height H -> (J,) bool: at least `min_hits`
    of the 14 rays of `ray_directions` hit a mean within `radius` H before `reach` H. `tree`: a
    cKDTree of `points` when the caller has one."""
    joints = np.asarray(joints, np.float64).reshape(-1, 3)
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(len(joints), dtype=bool)
    r, far = radius * height, reach * height
    tree = tree if tree is not None else cKDTree(points)
    out = np.zeros(len(joints), dtype=bool)
    for j, near in enumerate(tree.query_ball_point(joints, far + r)):
        out[j] = len(near) > 0 and int(ray_hits(joints[j], points[near], r, far).sum()) >= min_hits
    return out


#: Indices into BODY_JOINTS of the joints `pull_inside` may move (the core joints, not the tips).
PULLED = np.array([i for i, n in enumerate(BODY_JOINTS) if n in set(CORE_BODY_JOINTS)])


def bone_direction(body: np.ndarray, j: int) -> np.ndarray:
    """(3,) unit direction of joint j's limb in body (25, 3): from its parent to its first child
    (the child alone for the root, the parent alone for a leaf); +Y when they coincide."""
    children = [c for c, p in enumerate(BODY_PARENTS) if p == j]
    parent = BODY_PARENTS[j]
    head = body[parent] if parent >= 0 else body[j]
    tail = body[children[0]] if children else body[j]
    d = tail - head
    norm = np.linalg.norm(d)
    return d / norm if norm > 1e-9 else np.array([0.0, 1.0, 0.0])


def section_centres(joint: np.ndarray, direction: np.ndarray, points: np.ndarray, height: float) -> list[np.ndarray]:
    """Where `joint` (3,) may go in its cross-section across unit `direction` (the points (M, 3)
    within SLAB·H of the plane and RING·H of the joint, moved into that plane), best first: the
    mean of the whole section, then the means of the part of it within each of PART_RINGS of the
    section point nearest the joint (where a section through an arm also cuts the chest, or one
    through a foot the other foot, the whole section's mean lies between the two). Empty when
    fewer than MIN_SECTION points are in the section."""
    v = points - joint
    along = v @ direction
    across = v - along[:, None] * direction
    squared = np.einsum("md,md->m", across, across)
    near = (np.abs(along) <= SLAB * height) & (squared <= (RING * height) ** 2)
    if near.sum() < MIN_SECTION:
        return []
    section, squared = across[near], squared[near]
    parts = _parts_around_nearest(section, squared, height)
    return [joint + section.mean(axis=0)] + [joint + part for part in parts]


def surface_centres(joint: np.ndarray, points: np.ndarray, height: float) -> list[np.ndarray]:
    """Where `joint` (3,) may go when no place in its cross-section is inside (an empty section:
    a joint beside the surface, or one whose bone points away from it): the means of the points
    (M, 3) within each of PART_RINGS of the point nearest the joint."""
    v = points - joint
    return [joint + part for part in _parts_around_nearest(v, np.einsum("md,md->m", v, v), height)]


def _parts_around_nearest(offsets: np.ndarray, squared: np.ndarray, height: float) -> list[np.ndarray]:
    """offsets (M, 3) of points from a joint, their squared lengths (M,) -> the mean offset of
    those within each of PART_RINGS·H of the nearest one (parts of fewer than MIN_SECTION left out)."""
    if len(offsets) == 0:
        return []
    closest = offsets[np.argmin(squared)]
    d2 = np.einsum("md,md->m", offsets - closest, offsets - closest)
    parts = [offsets[d2 <= (ring * height) ** 2] for ring in PART_RINGS]
    return [part.mean(axis=0) for part in parts if len(part) >= MIN_SECTION]


def tested_points(points: np.ndarray) -> np.ndarray:
    """Gaussian means (N, 3) -> (min(N, PULL_POINTS), 3) float64: those the inside test runs
    against (a seeded subset of a larger cloud)."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) > PULL_POINTS:
        points = points[np.random.default_rng(0).choice(len(points), PULL_POINTS, replace=False)]
    return points


def pull_inside(body: np.ndarray, points: np.ndarray, height: float = 1.0) -> np.ndarray:
    """body (25, 3) joints in BODY_JOINTS order, Gaussian means (N, 3), height H -> (25, 3) with
    the core joints outside the cloud (PULL_POINTS of its means) moved to the centre of their
    cross-section."""
    out = np.asarray(body, np.float64).copy()
    points = tested_points(points)
    if len(points) == 0:
        return out
    tree = cKDTree(points)
    for j in PULLED[~inside_mask(out[PULLED], points, height, tree=tree)]:
        near = points[tree.query_ball_point(out[j], RING * height)]
        section = section_centres(out[j], bone_direction(out, j), near, height)
        centres = section + surface_centres(out[j], near, height)
        inside = inside_mask(np.array(centres), points, height, tree=tree) if centres else np.zeros(0, bool)
        if inside.any():
            out[j] = centres[int(np.argmax(inside))]
        elif section:
            out[j] = section[0]
    return out

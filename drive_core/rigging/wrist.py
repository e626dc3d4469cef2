"""Geometry after learning: the wrists at the arms' narrowest slice, the elbows in proportion.

Where GSDiff puts a wrist (J_Bip_*_Hand) along the arm follows the hand sizes it learnt: on the
unseen stylised val and development files it is off by up to 0.06 of the height H (a
small-handed anime avatar given the big hands of most stylised training rigs). The wrist
shows in the splats: going out along the forearm from the elbow, in slices SLICE apart, the width of the arm's Gaussians (those nearer to an arm bone than to any other body bone,
within REACH of the forearm's line) is least at the wrist. On the real training rigs (the
reference elbow and wrist given), wherever a slice between SEARCH_FROM and SEARCH_TO of the
forearm's extent is narrower than NARROWING times the widest on either side, it lies within
0.016 H of the reference wrist: on 13 of 16 stylised files and 19 of 31 realistic ones (every
sixth); the others show no such narrowing (armour, a mannequin's ball joints, cuffs) and keep
the model's wrist. `wrists_to_narrowest` slides the wrist along the forearm to that slice and the
elbow along the upper arm by its share of the arm's length, as scaling a straight arm about the
upper-arm joint would. A wrist within MIN_MOVE of the slice, or farther than MAX_MOVE from it,
and an arm with fewer than MIN_ARM_POINTS Gaussians are left as predicted.

Shapes: body (25, 3) in BODY_JOINTS order; points (N, 3); canonical units (height 1).
"""

from __future__ import annotations

import numpy as np

from drive_core.rigging.skinning import nearest_body_bones
from drive_core.skeleton import BODY_JOINTS

#: Slice spacing and the largest distance from the elbow-to-wrist line of the arm's
#: Gaussians (fractions of H).
SLICE = 0.005
REACH = 0.08
#: Slices averaged (a running mean) before the narrowest is found.
SMOOTHING = 3
#: The wrist is looked for between these shares of the forearm's extent: the EXTENT_QUANTILE of
#: the distances of its and the hand's Gaussians from the elbow along the elbow-to-wrist line.
SEARCH_FROM = 0.3
SEARCH_TO = 0.9
EXTENT_QUANTILE = 0.995
#: The narrowest slice counts as the wrist only when it is at most this share of the widest on
#: either side of it (the forearm within the search, the hand beyond).
NARROWING = 0.8
MIN_ARM_POINTS = 50
#: Every slice the wrist is looked for in must hold this many Gaussians (one synthetic
#: character's forearm: a median of 15 a slice at 8,000 splats, 38 at 20,000, 200 at 100,000).
MIN_SLICE_POINTS = 16
#: Moves (fractions of H) smaller than MIN_MOVE are left to the model (on the synthetic rigs the
#: reference wrist lies up to 0.02 H out from the narrowest slice); the wrist moves at most MAX_MOVE.
MIN_MOVE = 0.025
MAX_MOVE = 0.08
#: Indices into BODY_JOINTS of (upper arm, elbow, wrist, hand tip) for each side.
ARMS = tuple(tuple(BODY_JOINTS.index(f"J_Bip_{s}_{n}") for n in ("UpperArm", "LowerArm", "Hand", "HandTip_End"))
             for s in "LR")
#: Extra reach (fraction of H) of the cheap float32 pre-selection of Gaussians.
MARGIN = 1e-3


def narrowest_along(points: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> float | None:
    """The arm's Gaussian means (M, 3), the elbow (3,) and the unit direction (3,) out along the
    forearm -> distance along it from `origin` of the middle of the narrowest slice
    between SEARCH_FROM and SEARCH_TO of the extent, or None where the arm has too few points
    or no such narrowing (NARROWING), or a slice of the search with fewer than MIN_SLICE_POINTS.
    A slice's width is the larger extent of its means across the axis, along the two directions
    perpendicular to it (one of them horizontal)."""
    offset = points - origin
    along = offset @ axis
    side = np.cross(axis, (0.0, 0.0, 1.0))
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(axis, (1.0, 0.0, 0.0))
    side /= np.linalg.norm(side)
    across = np.stack([offset @ side, offset @ np.cross(axis, side)], axis=1)
    arm = (along > 0) & (np.linalg.norm(across, axis=1) < REACH)
    if arm.sum() < MIN_ARM_POINTS:
        return None
    along, across = along[arm], across[arm]
    extent = float(np.quantile(along, EXTENT_QUANTILE))
    count = int(extent / SLICE)
    if count < 4:
        return None
    bins = np.minimum((along / SLICE).astype(np.int64), count - 1)
    low = np.full((count, 2), np.inf)
    high = np.full((count, 2), -np.inf)
    np.minimum.at(low, bins, across)
    np.maximum.at(high, bins, across)
    filled = np.bincount(bins, minlength=count) >= MIN_SLICE_POINTS
    first, last = int(SEARCH_FROM * count), int(SEARCH_TO * count)
    if not filled[first:last].all():  # too few Gaussians to tell a wrist from sampling noise
        return None
    widths = np.where(filled, (high - low).max(axis=1), -np.inf)
    widths[~filled] = widths.max()  # a gap in the hand is not the arm's narrowest place
    smooth = np.convolve(widths, np.ones(SMOOTHING) / SMOOTHING, mode="same")
    best = first + int(np.argmin(smooth[first:last]))
    if best == first or best == count - 1:
        return None
    sides = min(smooth[first:best].max(), smooth[best + 1:].max())
    if smooth[best] > NARROWING * sides:  # no wrist to see: a tube, a mitten
        return None
    return (best + 0.5) * SLICE


def wrists_to_narrowest(body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """body (25, 3) canonical joints, the character's opaque Gaussian means (N, 3) -> (25, 3)
    float32 with each wrist slid along its arm to the arm's narrowest slice and the elbow with
    it (module docstring); the other joints unchanged."""
    out = np.array(body, dtype=np.float64, copy=True)
    points = np.asarray(points, np.float32).reshape(-1, 3)
    if len(points) == 0:
        return out.astype(np.float32)
    predicted = out.copy()  # each point's nearest bone: of the joints as predicted
    for upper, elbow, wrist, tip in ARMS:
        forearm, upper_arm = out[wrist] - out[elbow], out[elbow] - out[upper]
        length, upper_length = float(np.linalg.norm(forearm)), float(np.linalg.norm(upper_arm))
        if length < 1e-6 or upper_length < 1e-6:
            continue
        axis = forearm / length
        # only the Gaussians narrowest_along can keep need their nearest bone (the cost); a
        # margin keeps those float32 rounding would drop
        offset = points - out[elbow].astype(np.float32)
        along = offset @ axis.astype(np.float32)
        reach = np.linalg.norm(offset - along[:, None] * axis.astype(np.float32), axis=1) < REACH + MARGIN
        candidates = points[(along > -MARGIN) & reach]
        nearest = nearest_body_bones(candidates, predicted)
        own = candidates[np.isin(nearest, (upper, elbow, wrist, tip))].astype(np.float64)
        found = narrowest_along(own, out[elbow], axis)
        if found is None or not MIN_MOVE <= abs(found - length) <= MAX_MOVE:
            continue
        move = found - length
        out[wrist] += move * axis
        out[elbow] += move * upper_length / (upper_length + length) * upper_arm / upper_length
    return out.astype(np.float32)

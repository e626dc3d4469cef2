"""Geometry after learning: the knees centred across their legs.

On the unseen stylised val and development files the body model puts the knees (J_Bip_*_LowerLeg)
0.012-0.028 of the height H too far out to the side of the centroid of the leg's slice through
the knee, where the artists put them on it: across the character, the reference knees of the
real training rigs lie within 0.008 H of it on 15 of the 16 stylised files (an armoured knight:
0.013) and within 0.006 H on the 31 realistic ones looked at (every sixth). Front to back they
sit up to 0.026 H ahead of it, so only the side-to-side place is taken from the splats.
`knees_to_leg_centre` takes, for each leg, the opaque Gaussians nearer to one of its bones (thigh,
shin, foot) than to any other body bone and within SLICE of the plane across the leg (hip to
ankle) through the knee; their centroid within REACH of the knee, taken again about itself
(MEAN_SHIFT_STEPS in all), is the leg's centre, and the knee moves in that plane, along the
horizontal across the character, onto it. An offset below MIN_OFFSET or above MAX_OFFSET, or a
slice with fewer than MIN_SLICE_POINTS Gaussians, leaves the knee as predicted.

Shapes: body (25, 3) in BODY_JOINTS order; points (N, 3); canonical units (height 1, +X across).
"""

from __future__ import annotations

import numpy as np

from drive_core.rigging.skinning import nearest_body_bones
from drive_core.skeleton import BODY_JOINTS

#: Half-thickness of the slice through the knee and the reach of its centroid (fractions of H).
SLICE = 0.01
REACH = 0.08
MIN_SLICE_POINTS = 20
#: The centroid is taken again about the last one this many times (a mean shift).
MEAN_SHIFT_STEPS = 4
#: Offsets (fractions of H) the knee is moved by: smaller are left to the model, larger are not
#: taken for the leg's centre (a skirt's slice, a leg the slice misses).
MIN_OFFSET = 0.005
MAX_OFFSET = 0.05
#: Indices into BODY_JOINTS of (hip, knee, ankle) for each side.
LEGS = tuple(tuple(BODY_JOINTS.index(f"J_Bip_{s}_{n}") for n in ("UpperLeg", "LowerLeg", "Foot")) for s in "LR")
#: Extra thickness (fraction of H) of the cheap float32 pre-selection of the slice.
MARGIN = 1e-3


def knees_to_leg_centre(body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """body (25, 3) canonical joints, the character's opaque Gaussian means (N, 3) -> (25, 3)
    float32 with each knee moved across the character onto the centre of its leg's slice
    (module docstring); the other joints unchanged."""
    out = np.array(body, dtype=np.float64, copy=True)
    points = np.asarray(points, np.float32).reshape(-1, 3)
    if len(points) == 0:
        return out.astype(np.float32)
    predicted = out.copy()  # each point's nearest bone: of the joints as predicted
    for hip, knee, ankle in LEGS:
        leg = out[ankle] - out[hip]
        if np.linalg.norm(leg) < 1e-6:
            continue
        along = leg / np.linalg.norm(leg)
        across = np.array([1.0, 0.0, 0.0]) - along[0] * along  # +X, in the plane across the leg
        if np.linalg.norm(across) < 0.5:  # a leg lying along X: no side-to-side place to take
            continue
        across /= np.linalg.norm(across)
        # the slice first: only its Gaussians need their nearest bone (the cost)
        candidates = points[np.abs((points - out[knee].astype(np.float32)) @ along.astype(np.float32)) < SLICE + MARGIN]
        candidates = candidates[np.abs((candidates.astype(np.float64) - out[knee]) @ along) < SLICE]
        nearest = nearest_body_bones(candidates, predicted)
        in_slice = candidates[np.isin(nearest, (hip, knee, ankle))].astype(np.float64)
        shift, found = 0.0, True
        for _ in range(MEAN_SHIFT_STEPS):  # a knee off the centre sees its side of the leg most
            near = in_slice[np.linalg.norm(in_slice - (out[knee] + shift * across), axis=1) < REACH]
            if len(near) < MIN_SLICE_POINTS:
                found = False
                break
            shift = float((near.mean(axis=0) - out[knee]) @ across)
        if found and MIN_OFFSET <= abs(shift) <= MAX_OFFSET:
            out[knee] += shift * across
    return out.astype(np.float32)

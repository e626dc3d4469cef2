"""Geometry after learning: the hand tips moved to the ends of the fingers.

GSDiff places a hand tip (J_Bip_*_HandTip_End, the leaf past each hand) with the largest error of
the body joints: its place along the hand is nearly right, its direction off by a few degrees,
which at a hand's length is 2% of the height. The fingers' end is plain in the splats, so
`hand_tips_to_fingertips` finds it: the Gaussians within HAND_REACH hand lengths of the hand
joint that are nearer to the hand's bone (hand to tip) than to any other body bone are the
hand's; the tip goes to the mean of those within TIP_BAND of the farthest along the hand (the
TIP_QUANTILE of their distances along it, which floaters and a stray splat do not move). A hand with fewer than MIN_HAND_POINTS such Gaussians, or whose new tip
would be more than MAX_TIP_MOVE hand lengths away, keeps its tip.

Shapes: body (25, 3) in BODY_JOINTS order; points (N, 3); canonical units (height 1).
"""

from __future__ import annotations

import numpy as np

from drive_core.rigging.skinning import nearest_body_bones
from drive_core.skeleton import BODY_JOINTS

#: Band (canonical units) below the hand's farthest extent whose Gaussians' mean is the new tip.
TIP_BAND = 0.005
#: The hand's extent along its direction: this quantile of its Gaussians' distances along it.
TIP_QUANTILE = 0.99
MIN_HAND_POINTS = 12
#: The hand's Gaussians are looked for within this many hand lengths of the hand joint.
HAND_REACH = 1.5
#: A tip moves at most this many hand lengths (hand joint to the tip GSDiff gave).
MAX_TIP_MOVE = 0.5
#: Indices into BODY_JOINTS of (hand, its tip) for each side.
HAND_TIPS = tuple((BODY_JOINTS.index(f"J_Bip_{s}_Hand"), BODY_JOINTS.index(f"J_Bip_{s}_HandTip_End")) for s in "LR")


def hand_tips_to_fingertips(body: np.ndarray, points: np.ndarray) -> np.ndarray:
    """body (25, 3) canonical joints, the character's opaque Gaussian means (N, 3) -> (25, 3)
    float32 with each hand tip at the end of its hand's Gaussians (module docstring); the other
    joints unchanged."""
    out = np.array(body, dtype=np.float64, copy=True)
    points = np.asarray(points, np.float32).reshape(-1, 3)
    for hand, tip in HAND_TIPS:
        axis = out[tip] - out[hand]
        length = float(np.linalg.norm(axis))
        if length < 1e-6 or len(points) == 0:
            continue
        axis /= length
        reach = HAND_REACH * length
        offset = points - out[hand].astype(np.float32)
        near = points[np.einsum("nd,nd->n", offset, offset) <= reach * reach]
        if len(near) < MIN_HAND_POINTS:
            continue
        # the hand's bone is the hand joint's (to the tip); the tip, a leaf, owns only its own
        # point, which lies on that bone, so a point nearest to it is the hand's too
        nearest = nearest_body_bones(near, out)
        own = near[(nearest == hand) | (nearest == tip)]
        if len(own) < MIN_HAND_POINTS:
            continue
        along = (own - out[hand]) @ axis
        end = own[along >= np.quantile(along, TIP_QUANTILE) - TIP_BAND].mean(axis=0, dtype=np.float64)
        if np.linalg.norm(end - out[tip]) <= MAX_TIP_MOVE * length:
            out[tip] = end
    return out.astype(np.float32)

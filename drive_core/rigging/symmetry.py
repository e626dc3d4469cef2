"""Left/right symmetry of the predicted body: a humanoid's rest pose mirrors its left side onto
its right about the plane through its centre line, and the body model's left and right joints
miss that by a little each. A pair that is nearly mirrored already (within SYMMETRY_SNAP of the
height, canonical frame: +X to one side, height 1) is moved to the mean of the two, exactly
mirrored; a pair further apart (an arm raised on one side) is left as predicted.

On the 16 real val humanoids (`drive eval --real data/real --split val --categories
realistic,stylised`, with and without `--no-symmetry`): body IoU 77.9 → 78.7, body MJE 2.41 → 2.38
(every realistic file's MJE lower), stylised body IoU 37.6 → 40.8; realistic 96.3 → 95.9 (one
joint more outside the 3% tolerance on two files, one inside on another). A snap of 0.08 gives
the same figures there.
"""

from __future__ import annotations

import numpy as np

from drive_core.skeleton import BODY_JOINTS

#: Pairs whose mirror images lie within this of each other (canonical units, height 1) are made
#: exactly symmetric.
SYMMETRY_SNAP = 0.04
#: (P, 2) indices into BODY_JOINTS of each left joint and its right counterpart.
MIRROR_PAIRS = np.array([(i, BODY_JOINTS.index(n.replace("_L_", "_R_"))) for i, n in enumerate(BODY_JOINTS)
                         if "_L_" in n])
#: The centre-line joints whose median x is the mirror plane (the head top's end left out).
CENTRE_LINE = np.array([i for i, n in enumerate(BODY_JOINTS) if "_C_" in n and not n.endswith("_End")])


def _mirrored(points: np.ndarray, plane: float) -> np.ndarray:
    """points (..., 3) reflected about the plane x = plane."""
    return points * [-1.0, 1.0, 1.0] + [2.0 * plane, 0.0, 0.0]


def symmetric_body(body: np.ndarray, snap: float = SYMMETRY_SNAP) -> np.ndarray:
    """body: (25, 3) canonical joints in BODY_JOINTS order -> (25, 3) float32, each left/right
    pair within `snap` of mirroring made to mirror exactly about x = the centre line's median x."""
    out = np.asarray(body, dtype=np.float64).copy()
    plane = float(np.median(out[CENTRE_LINE, 0]))
    left, mirrored = out[MIRROR_PAIRS[:, 0]], _mirrored(out[MIRROR_PAIRS[:, 1]], plane)
    near = np.linalg.norm(left - mirrored, axis=1) < snap
    mean = 0.5 * (left[near] + mirrored[near])
    out[MIRROR_PAIRS[near, 0]] = mean
    out[MIRROR_PAIRS[near, 1]] = _mirrored(mean, plane)
    return out.astype(np.float32)

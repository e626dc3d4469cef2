"""Left/right symmetry of the predicted body (drive_core.rigging.symmetry): nearly mirrored pairs
are made to mirror exactly about the centre line, pairs further apart are left alone."""

from __future__ import annotations

import numpy as np

from drive_core.rigging.symmetry import CENTRE_LINE, MIRROR_PAIRS, SYMMETRY_SNAP, symmetric_body
from drive_core.skeleton import BODY_JOINTS

FLIP = np.array([-1.0, 1.0, 1.0])


def mirrored_body(plane: float = 0.0, seed: int = 0) -> np.ndarray:
    """(25, 3): random left joints, right joints their mirror images about x = plane, the centre
    line on the plane."""
    rng = np.random.default_rng(seed)
    body = rng.uniform(-0.5, 0.5, (len(BODY_JOINTS), 3))
    body[CENTRE_LINE, 0] = plane
    body[MIRROR_PAIRS[:, 1]] = body[MIRROR_PAIRS[:, 0]] * FLIP + [2 * plane, 0.0, 0.0]
    return body


def test_every_left_joint_has_its_right_counterpart():
    names = [(BODY_JOINTS[l], BODY_JOINTS[r]) for l, r in MIRROR_PAIRS]
    assert len(names) == 9 and all(l.replace("_L_", "_R_") == r for l, r in names)
    assert "J_Bip_C_Hips" in [BODY_JOINTS[i] for i in CENTRE_LINE]


def test_a_nearly_mirrored_pair_meets_halfway_and_a_far_one_stays():
    plane = 0.3
    body = mirrored_body(plane)
    hand_l, hand_r = BODY_JOINTS.index("J_Bip_L_Hand"), BODY_JOINTS.index("J_Bip_R_Hand")
    knee_l, knee_r = BODY_JOINTS.index("J_Bip_L_LowerLeg"), BODY_JOINTS.index("J_Bip_R_LowerLeg")
    noisy = body.copy()
    noisy[knee_l] += [0.01, -0.006, 0.004]  # 1.3% of the height off: snapped
    noisy[hand_r] += [0.0, 0.2, 0.0]        # a raised hand: left as it is
    out = symmetric_body(noisy).astype(np.float64)
    np.testing.assert_allclose(out[knee_l], body[knee_l] + [0.005, -0.003, 0.002], atol=1e-6)
    np.testing.assert_allclose(out[knee_r], out[knee_l] * FLIP + [2 * plane, 0, 0], atol=1e-6)
    np.testing.assert_allclose(out[[hand_l, hand_r]], noisy[[hand_l, hand_r]], atol=1e-6)
    others = np.setdiff1d(np.arange(len(BODY_JOINTS)), [knee_l, knee_r, hand_l, hand_r])
    np.testing.assert_allclose(out[others], body[others], atol=1e-6)  # already mirrored: unchanged
    assert symmetric_body(noisy).dtype == np.float32


def test_the_snap_bounds_what_moves():
    body = mirrored_body(seed=1)
    elbow = BODY_JOINTS.index("J_Bip_L_LowerArm")
    just_in, just_out = body.copy(), body.copy()
    just_in[elbow, 1] += 0.99 * SYMMETRY_SNAP
    just_out[elbow, 1] += 1.01 * SYMMETRY_SNAP
    assert not np.allclose(symmetric_body(just_in)[elbow], just_in[elbow], atol=1e-6)
    np.testing.assert_allclose(symmetric_body(just_out), just_out, atol=1e-6)

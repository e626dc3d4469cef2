"""The wrists slid to the arms' narrowest slice (drive_core.rigging.wrist), on a T-posed figure made
of a torso cylinder and two arms (a forearm tube, a thin wrist, a flat, wide hand) whose wrists
are known."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.rigging.wrist import MAX_MOVE, MIN_MOVE, SLICE, narrowest_along, wrists_to_narrowest
from drive_core.skeleton import BODY_JOINTS

ARM_Y, SHOULDER_X, WRIST_X, HAND_END_X = 0.8, 0.1, 0.49, 0.62  # the wrist: x in [0.48, 0.50]
J = {name: i for i, name in enumerate(BODY_JOINTS)}


def _tube(rng, n, x0, x1, half_y, half_z):
    """(n, 3) points on an elliptic tube along x at the arm's height."""
    a, x = rng.uniform(0, 2 * np.pi, n), rng.uniform(x0, x1, n)
    return np.stack([x, ARM_Y + half_y * np.cos(a), half_z * np.sin(a)], axis=1)


def _arm(rng, side: float) -> np.ndarray:
    parts = [_tube(rng, 12_000, SHOULDER_X, 0.48, 0.03, 0.03), _tube(rng, 800, 0.48, 0.50, 0.012, 0.012),
             _tube(rng, 4_000, 0.50, HAND_END_X, 0.045, 0.012)]
    arm = np.concatenate(parts)
    arm[:, 0] *= side
    return arm


def t_posed_figure(seed: int = 0) -> np.ndarray:
    """(N, 3) points: a torso cylinder (r 0.1, y 0.4..0.85) and the two arms."""
    rng = np.random.default_rng(seed)
    a, y = rng.uniform(0, 2 * np.pi, 20_000), rng.uniform(0.4, 0.85, 20_000)
    torso = np.stack([0.1 * np.cos(a), y, 0.1 * np.sin(a)], axis=1)
    return np.concatenate([torso, _arm(rng, 1.0), _arm(rng, -1.0)])


def _body(wrist_x: float, elbow_x: float = 0.3) -> np.ndarray:
    """Body joints: the centre line at x = 0, the legs below the torso, the arms along ±x."""
    body = np.zeros((len(BODY_JOINTS), 3), np.float32)
    for name, y in (("Hips", 0.45), ("Spine", 0.55), ("Chest", 0.62), ("UpperChest", 0.7), ("Neck", 0.85),
                    ("Head", 0.92), ("HeadTop_End", 1.0)):
        body[J[f"J_Bip_C_{name}"]] = (0.0, y, 0.0)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, x in (("Shoulder", 0.05), ("UpperArm", SHOULDER_X), ("LowerArm", elbow_x), ("Hand", wrist_x),
                        ("HandTip_End", HAND_END_X)):
            body[J[f"J_Bip_{side}_{name}"]] = (sign * x, ARM_Y, 0.0)
        for name, y in (("UpperLeg", 0.4), ("LowerLeg", 0.2), ("Foot", 0.02), ("ToeBase", 0.0)):
            body[J[f"J_Bip_{side}_{name}"]] = (sign * 0.06, y, 0.05 if name == "ToeBase" else 0.0)
    return body


def test_the_narrowest_slice_of_the_arm_is_its_wrist():
    found = narrowest_along(t_posed_figure(), np.array([SHOULDER_X, ARM_Y, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert found is not None
    assert abs(SHOULDER_X + found - WRIST_X) <= SLICE + 1e-9


@pytest.mark.parametrize("wrist_x", [0.45, 0.53])
def test_a_wrist_off_along_the_arm_slides_to_it_with_its_elbow(wrist_x):
    body = _body(wrist_x)
    out = wrists_to_narrowest(body, t_posed_figure())
    for side, sign in (("L", 1.0), ("R", -1.0)):
        upper, elbow, wrist = (J[f"J_Bip_{side}_{n}"] for n in ("UpperArm", "LowerArm", "Hand"))
        assert abs(sign * out[wrist, 0] - WRIST_X) <= SLICE + 1e-6
        np.testing.assert_allclose(out[wrist, 1:], body[wrist, 1:], atol=1e-6)  # along the arm only
        share_before = (body[elbow, 0] - body[upper, 0]) / (body[wrist, 0] - body[upper, 0])
        share_after = (out[elbow, 0] - out[upper, 0]) / (out[wrist, 0] - out[upper, 0])
        assert share_after == pytest.approx(share_before, abs=1e-5)
    moved = [J[f"J_Bip_{s}_{n}"] for s in "LR" for n in ("LowerArm", "Hand")]
    np.testing.assert_array_equal(np.delete(out, moved, axis=0), np.delete(body, moved, axis=0))
    assert out.dtype == np.float32


@pytest.mark.parametrize("wrist_x", [WRIST_X - MAX_MOVE - 0.02, WRIST_X + MIN_MOVE - 0.01])
def test_a_wrist_too_far_from_the_slice_or_close_to_it_stays(wrist_x):
    body = _body(wrist_x, elbow_x=0.25)
    np.testing.assert_array_equal(wrists_to_narrowest(body, t_posed_figure()), body)


def test_an_arm_without_a_narrowing_and_an_empty_cloud_leave_the_joints():
    rng = np.random.default_rng(2)
    tubes = np.concatenate([_tube(rng, 16_000, SHOULDER_X, HAND_END_X, 0.03, 0.03) * (s, 1.0, 1.0) for s in (1.0, -1.0)])
    body = _body(0.46)
    np.testing.assert_array_equal(wrists_to_narrowest(body, tubes), body)
    np.testing.assert_array_equal(wrists_to_narrowest(body, np.zeros((0, 3))), body)

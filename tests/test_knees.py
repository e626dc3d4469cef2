"""The knees centred across their legs (drive_core.rigging.knees), on a figure made of a torso
cylinder over two leg cylinders whose centres are known."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.rigging.knees import MAX_OFFSET, MIN_OFFSET, knees_to_leg_centre
from drive_core.skeleton import BODY_JOINTS

LEG_X, KNEE_Y = 0.1, 0.25
J = {name: i for i, name in enumerate(BODY_JOINTS)}
KNEES = [J["J_Bip_L_LowerLeg"], J["J_Bip_R_LowerLeg"]]


def _cylinder(rng, n, x, radius, y0, y1):
    a, y = rng.uniform(0, 2 * np.pi, n), rng.uniform(y0, y1, n)
    return np.stack([x + radius * np.cos(a), y, radius * np.sin(a)], axis=1)


def two_legged_figure(seed: int = 0) -> np.ndarray:
    """(N, 3) points: a torso (r 0.15, y 0.45..0.9) on two legs (r 0.05 at x = ±LEG_X, y 0..0.47)."""
    rng = np.random.default_rng(seed)
    return np.concatenate([_cylinder(rng, 20_000, 0.0, 0.15, 0.45, 0.9), _cylinder(rng, 10_000, LEG_X, 0.05, 0.0, 0.47),
                           _cylinder(rng, 10_000, -LEG_X, 0.05, 0.0, 0.47)])


def _body(knee_x: float) -> np.ndarray:
    """Body joints: the centre line at x = 0, the arms out over the torso, the knees at ±knee_x."""
    body = np.zeros((len(BODY_JOINTS), 3), np.float32)
    for name, y in (("Hips", 0.5), ("Spine", 0.6), ("Chest", 0.7), ("UpperChest", 0.78), ("Neck", 0.9),
                    ("Head", 0.95), ("HeadTop_End", 1.0)):
        body[J[f"J_Bip_C_{name}"]] = (0.0, y, 0.0)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, x in (("Shoulder", 0.05), ("UpperArm", 0.15), ("LowerArm", 0.3), ("Hand", 0.45), ("HandTip_End", 0.55)):
            body[J[f"J_Bip_{side}_{name}"]] = (sign * x, 0.85, 0.0)
        body[J[f"J_Bip_{side}_UpperLeg"]] = (sign * LEG_X, 0.45, 0.0)
        body[J[f"J_Bip_{side}_LowerLeg"]] = (sign * knee_x, KNEE_Y, 0.02)
        body[J[f"J_Bip_{side}_Foot"]] = (sign * LEG_X, 0.04, 0.0)
        body[J[f"J_Bip_{side}_ToeBase"]] = (sign * LEG_X, 0.0, 0.06)
    return body


@pytest.mark.parametrize("knee_x", [LEG_X + 0.03, LEG_X - 0.02])
def test_a_knee_off_to_the_side_moves_onto_its_legs_centre(knee_x):
    body = _body(knee_x)
    out = knees_to_leg_centre(body, two_legged_figure())
    for knee, sign in zip(KNEES, (1.0, -1.0)):
        # the leg's axis leans by the knee's offset, so the move is in the plane across it: x to
        # the centre, y and z by a hair
        assert sign * out[knee, 0] == pytest.approx(LEG_X, abs=0.003)
        np.testing.assert_allclose(out[knee, 1:], body[knee, 1:], atol=0.002)
    np.testing.assert_array_equal(np.delete(out, KNEES, axis=0), np.delete(body, KNEES, axis=0))
    assert out.dtype == np.float32


@pytest.mark.parametrize("knee_x", [LEG_X + MIN_OFFSET / 2, LEG_X + MAX_OFFSET + 0.02])
def test_a_knee_nearly_centred_or_off_the_leg_stays(knee_x):
    body = _body(knee_x)
    np.testing.assert_array_equal(knees_to_leg_centre(body, two_legged_figure()), body)


def test_an_empty_cloud_leaves_the_joints():
    body = _body(LEG_X + 0.03)
    np.testing.assert_array_equal(knees_to_leg_centre(body, np.zeros((0, 3))), body)

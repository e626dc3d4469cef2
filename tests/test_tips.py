"""Hand tips moved to the ends of the fingers (drive_core.rigging.tips), against a generated
character's true tips and hand-made clouds."""

from __future__ import annotations

import numpy as np

from drive_core.data.synthetic import generate_character
from drive_core.rigging.tips import HAND_TIPS, TIP_BAND, hand_tips_to_fingertips
from drive_core.skeleton import BODY_JOINTS

HAND, TIP = HAND_TIPS[0]  # the left hand


def _turned(v: np.ndarray, degrees: float) -> np.ndarray:
    """v (3,) turned about +Z."""
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]) @ v


def test_tips_off_by_twenty_degrees_and_short_go_back_to_the_generated_fingertips():
    """A generated character (height 1): each true tip turned 20 degrees about its hand and cut to
    three quarters of the hand's length comes back to within 1% of the height of the true tip,
    nearer than it was; no other joint moves."""
    character = generate_character(seed=3, n_splats=40_000)
    lo, hi = character.gaussians.robust_bounds()
    scale = 1.0 / float(hi[1] - lo[1])
    skeleton = character.skeleton
    truth = np.array([skeleton.positions[skeleton.names.index(n)] for n in BODY_JOINTS]) * scale
    g = character.gaussians
    points = g.means[g.opacities >= 0.2] * scale
    body = truth.copy()
    for hand, tip in HAND_TIPS:
        body[tip] = body[hand] + 0.75 * _turned(truth[tip] - truth[hand], 20.0)
    out = hand_tips_to_fingertips(body, points)
    for hand, tip in HAND_TIPS:
        assert np.linalg.norm(out[tip] - truth[tip]) < 0.01
        assert np.linalg.norm(out[tip] - truth[tip]) < 0.5 * np.linalg.norm(body[tip] - truth[tip])
    others = [j for j in range(len(BODY_JOINTS)) if j not in {tip for _, tip in HAND_TIPS}]
    np.testing.assert_allclose(out[others], body[others], atol=1e-6)


def _hand_beside_a_thigh(seed: int = 0, hand_points: int = 2_000) -> tuple[np.ndarray, np.ndarray]:
    """(body (25, 3), points): a left hand hanging along -Y from the origin (a 2 x 10 x 4 cm box,
    fingertips at y = -0.1) 3 cm from a thigh that runs past it, with the leg's bone along the
    thigh; the predicted tip is short (y = -0.08). Every other joint is far away."""
    rng = np.random.default_rng(seed)
    hand = rng.uniform([-0.01, -0.1, -0.02], [0.01, 0.0, 0.02], (hand_points, 3))
    a, y = rng.uniform(0, 2 * np.pi, 20_000), rng.uniform(-0.3, 0.3, 20_000)
    thigh = np.stack([0.045 + 0.015 * np.cos(a), y, 0.015 * np.sin(a)], axis=1)
    body = np.zeros((len(BODY_JOINTS), 3)) + [0.0, 5.0, 0.0]
    body[:, 0] = np.linspace(-1.0, 1.0, len(BODY_JOINTS))
    index = {n: BODY_JOINTS.index(n) for n in BODY_JOINTS}
    body[index["J_Bip_L_LowerArm"]] = [0.0, 0.25, 0.0]
    body[HAND], body[TIP] = [0.0, 0.0, 0.0], [0.0, -0.08, 0.0]
    body[index["J_Bip_L_UpperLeg"]], body[index["J_Bip_L_LowerLeg"]] = [0.045, 0.3, 0.0], [0.045, -0.3, 0.0]
    return body, np.concatenate([hand, thigh])


def test_the_tip_goes_to_the_end_of_the_hand_not_down_the_thigh_beside_it():
    body, points = _hand_beside_a_thigh()
    out = hand_tips_to_fingertips(body, points)
    assert np.linalg.norm(out[TIP] - [0.0, -0.1 + TIP_BAND / 2, 0.0]) < 0.003
    np.testing.assert_allclose(np.delete(out, TIP, axis=0), np.delete(body, TIP, axis=0), atol=1e-6)


def test_a_hand_with_too_few_gaussians_keeps_its_tip():
    body, points = _hand_beside_a_thigh(hand_points=5)
    out = hand_tips_to_fingertips(body, points)
    np.testing.assert_allclose(out[TIP], body[TIP], atol=1e-6)
    np.testing.assert_allclose(hand_tips_to_fingertips(body, np.zeros((0, 3))), body, atol=1e-6)

"""The head joint lowered onto the neck (drive_core.rigging.neck), on a figure made of a torso
cylinder, a thin neck cylinder and a big head sphere whose neck is known."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.rigging.neck import HEAD_ABOVE_NECK, MAX_DROP, head_onto_neck, neck_height
from drive_core.skeleton import BODY_JOINTS

NECK_BOTTOM, NECK_TOP = 0.50, 0.56
HEAD, NECK = BODY_JOINTS.index("J_Bip_C_Head"), BODY_JOINTS.index("J_Bip_C_Neck")


def _cylinder(rng, n, radius, y0, y1):
    a, y = rng.uniform(0, 2 * np.pi, n), rng.uniform(y0, y1, n)
    return np.stack([radius * np.cos(a), y, radius * np.sin(a)], axis=1)


def _sphere(rng, n, radius, centre_y):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True) * radius + [0.0, centre_y, 0.0]


def big_headed_figure(seed: int = 0) -> np.ndarray:
    """(N, 3) surface points: torso r 0.15 up to the neck, neck r 0.03, head r 0.2 (top at 0.96)."""
    rng = np.random.default_rng(seed)
    return np.concatenate([_cylinder(rng, 30_000, 0.15, 0.0, NECK_BOTTOM), _cylinder(rng, 3_000, 0.03, NECK_BOTTOM, NECK_TOP),
                           _sphere(rng, 30_000, 0.2, NECK_TOP + 0.2)])


def _body(head_y: float) -> np.ndarray:
    body = np.zeros((len(BODY_JOINTS), 3), np.float32)
    body[:, 1] = np.linspace(0.0, 0.9, len(BODY_JOINTS))
    body[HEAD, 1], body[NECK, 1] = head_y, head_y - 0.05
    return body


def test_the_narrowest_slice_below_the_head_is_the_neck():
    y = neck_height(big_headed_figure())
    assert NECK_BOTTOM <= y <= NECK_TOP


def test_a_head_joint_above_the_neck_comes_down_onto_it_with_the_neck_joint():
    body = _body(0.68)
    out = head_onto_neck(body, big_headed_figure())
    assert NECK_BOTTOM + HEAD_ABOVE_NECK <= out[HEAD, 1] <= NECK_TOP + HEAD_ABOVE_NECK
    np.testing.assert_allclose(out[HEAD, 1] - out[NECK, 1], 0.05, atol=1e-6)  # moved together
    np.testing.assert_array_equal(np.delete(out, [HEAD, NECK], axis=0), np.delete(body, [HEAD, NECK], axis=0))
    np.testing.assert_array_equal(out[[HEAD, NECK]][:, [0, 2]], body[[HEAD, NECK]][:, [0, 2]])  # straight down
    assert out.dtype == body.dtype


@pytest.mark.parametrize("head_y", [
    0.56,                                      # already there (less than MIN_DROP above it)
    0.45,                                      # below the neck: never moved up
    NECK_TOP + HEAD_ABOVE_NECK + MAX_DROP + 0.02,  # too far above: that narrowing is not its neck
])
def test_a_head_joint_the_rule_does_not_cover_stays(head_y):
    body = _body(head_y)
    np.testing.assert_array_equal(head_onto_neck(body, big_headed_figure()), body)


def test_a_shape_without_a_neck_leaves_the_joints():
    rng = np.random.default_rng(1)
    column = _cylinder(rng, 40_000, 0.15, 0.0, 1.0)
    assert neck_height(column) is None
    body = _body(0.9)
    np.testing.assert_array_equal(head_onto_neck(body, column), body)
    assert neck_height(np.zeros((0, 3))) is None

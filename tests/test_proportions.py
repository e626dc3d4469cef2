"""Super-deformed proportions (drive_core.data.proportions) against hand-computed skinning, and
the chibi characters they make."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from drive_core.data.proportions import CHIBI_SPANS, Proportions, deform_character, draw_proportions, region_of
from drive_core.skeleton import Skeleton

NAMES = ("J_Bip_C_Hips", "J_Bip_C_Head", "J_Bip_C_HeadTop_End", "J_Sec_Hair1_01", "J_Sec_Hair2_01")


def _toy() -> tuple[np.ndarray, np.ndarray, Skeleton]:
    """Hips at 1 m, the head joint at 1.5 m, its top at 2 m, a hair chain from the crown down
    the back of the head; a foot vertex on the hips, one on the neck split half and half, one on
    the face, the crown and the hair's end."""
    sk = Skeleton(NAMES, np.array([-1, 0, 1, 1, 3]),
                  np.array([[0, 1, 0], [0, 1.5, 0], [0, 2, 0], [0, 1.9, -0.1], [0, 1.3, -0.2]]),
                  ("body", "body", "body", "hair", "hair"))
    verts = np.array([[0, 0, 0], [0, 1.5, 0], [0.1, 1.8, 0], [0, 2, 0], [0, 1.3, -0.2]], dtype=np.float64)
    weights = np.array([[1, 0, 0, 0, 0], [0.5, 0.5, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 0, 1]],
                       dtype=np.float32)
    return verts, weights, sk


def test_regions_follow_the_nearest_body_ancestor():
    _, _, sk = _toy()
    # the hair joint above the head joint rides the head; the one below it hangs like long hair
    assert region_of(sk) == ["torso", "head", "head", "head", "long hair"]


def test_identity_keeps_the_character():
    verts, weights, sk = _toy()
    out, moved = deform_character(verts, weights, sk, Proportions())
    np.testing.assert_allclose(out, verts, atol=1e-6)
    np.testing.assert_allclose(moved.positions, sk.positions, atol=1e-6)


def test_head_and_torso_maps_match_hand_computed_skinning():
    """head 2, torso 0.5: the hips stay at (0, 1, 0); the head joint comes down to 1.25 (the
    torso map halves the hips->head offset); the head's top at 1.25 + 2 * 0.5 = 2.25; the face
    vertex (0.1, 1.8) goes to (0.2, 1.25 + 0.6); the hair's top joint to (0, 1.25 + 0.8, -0.2);
    its end hangs from it by the head's map, to (0, 2.05 - 1.2, -0.4), and the vertex on it
    stays on it (the long-hair map diag(2, 0.5, 2) applies to what hangs below); the foot goes
    to y = 0.5.
    Then everything is lifted by 0.5 and scaled by 2 / 1.75 back to the input's height."""
    verts, weights, sk = _toy()
    out, moved = deform_character(verts, weights, sk, Proportions(head=2.0, torso=0.5, legs=1.0))
    scale = 2.0 / 1.75
    expect_joints = np.array([[0, 0.5, 0], [0, 0.75, 0], [0, 1.75, 0], [0, 1.55, -0.2], [0, 0.35, -0.4]]) * scale
    np.testing.assert_allclose(moved.positions, expect_joints, atol=1e-5)
    # the neck vertex blends two maps that agree at the joint: it stays on the joint
    expect_verts = np.array([[0, 0, 0], [0, 0.75, 0], [0.2, 1.35, 0], [0, 1.75, 0], [0, 0.35, -0.4]]) * scale
    np.testing.assert_allclose(out, expect_verts, atol=1e-5)
    assert out[:, 1].min() == pytest.approx(0.0) and out[:, 1].max() == pytest.approx(2.0)


def test_draws_stay_in_their_spans():
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = draw_proportions(rng)
        for name, (lo, hi) in CHIBI_SPANS:
            assert lo <= getattr(p, name) <= hi


@pytest.mark.skipif(importlib.util.find_spec("anny") is None, reason="MakeHuman body data missing")
def test_chibi_characters_have_big_heads_and_joints_inside():
    """A chibi character's head (head joint to the top) takes a larger share of its height than
    the same seed's anime character; it stands on the ground at the drawn height, and its body
    joints lie within the splats' bounds."""
    from drive_core.data.synthetic import CHIBI, generate_character

    for seed in (6, 7):
        plain = generate_character(seed, 3000)
        chibi = generate_character(seed, 3000, CHIBI)
        assert plain.description["chibi"] == {k: 1.0 for k in plain.description["chibi"]}
        assert chibi.description["chibi"]["head"] > 1.3

        def head_share(c):
            y = c.skeleton.positions[c.skeleton.names.index("J_Bip_C_Head"), 1]
            top = c.gaussians.means[:, 1].max()
            return (top - y) / top

        assert head_share(chibi) > head_share(plain) + 0.1
        m = chibi.gaussians.means
        assert abs(m[:, 1].min()) < 0.05 and abs(m[:, 1].max() - chibi.description["height"]) < 0.05 * m[:, 1].max()
        body = chibi.skeleton.positions[:22]
        assert (body >= m.min(axis=0) - 0.02).all() and (body <= m.max(axis=0) + 0.02).all()

"""Body joints pulled inside the character (drive_core.rigging.refine), against hand-made clouds."""

from __future__ import annotations

import numpy as np

from drive_core.rigging.refine import PULLED, inside_mask, pull_inside, section_centres
from drive_core.skeleton import BODY_JOINTS


def cylinder(radius=0.05, length=0.6, n=20_000, seed=0) -> np.ndarray:
    """(n, 3) points on a closed cylinder along y, centred at the origin (a limb)."""
    rng = np.random.default_rng(seed)
    a, y = rng.uniform(0, 2 * np.pi, n), rng.uniform(-length / 2, length / 2, n)
    side = np.stack([radius * np.cos(a), y, radius * np.sin(a)], axis=1)
    cap_r, cap_a = radius * np.sqrt(rng.uniform(0, 1, 2000)), rng.uniform(0, 2 * np.pi, 2000)
    caps = np.stack([cap_r * np.cos(cap_a), np.where(np.arange(2000) % 2, 1, -1) * length / 2, cap_r * np.sin(cap_a)], 1)
    return np.concatenate([side, caps])


def test_a_joint_in_the_limb_is_inside_and_one_outside_is_not():
    cloud = cylinder()
    inside = inside_mask(np.array([[0, 0, 0], [0.02, 0.1, 0], [0.15, 0, 0], [0, 0, 0.1]]), cloud, 1.0)
    assert inside.tolist() == [True, True, False, False]
    assert not inside_mask(np.zeros((1, 3)), np.zeros((0, 3)), 1.0).any()


def test_pull_inside_moves_only_the_joints_outside_into_the_cross_section():
    cloud = cylinder()
    body = np.zeros((len(BODY_JOINTS), 3))
    body[:, 1] = np.linspace(-0.2, 0.2, len(BODY_JOINTS))
    outside = PULLED[3]
    body[outside] = [0.07, 0.05, 0.0]            # 2 cm off the surface
    tip = len(BODY_JOINTS) - 1                   # an *_End tip: never moved
    body[tip] = [0.2, 0.0, 0.0]
    out = pull_inside(body, cloud)
    assert inside_mask(out[outside:outside + 1], cloud, 1.0)[0]
    assert np.hypot(out[outside, 0], out[outside, 2]) < 0.04   # near the axis now
    assert abs(out[outside, 1] - 0.05) < 0.02                 # at the same place along the limb
    others = [j for j in range(len(BODY_JOINTS)) if j != outside]
    np.testing.assert_array_equal(out[others], body[others])


def test_a_section_through_two_limbs_pulls_the_joint_into_the_nearer_one():
    """An arm beside the chest: the cross-section across the arm cuts both, and its mean lies in
    the gap between them. The joint goes into the arm, the part of the section nearest it."""
    chest = cylinder(radius=0.1, length=0.6, n=80_000, seed=1)
    arm = cylinder(radius=0.03, length=0.6, n=8_000, seed=2) + [0.17, 0.0, 0.0]
    cloud = np.concatenate([chest, arm])
    body = np.zeros((len(BODY_JOINTS), 3))
    body[:, 1] = np.linspace(-0.25, 0.25, len(BODY_JOINTS))  # every bone along +y: sections are y slices
    j = PULLED[5]
    body[j] = [0.215, body[j, 1], 0.0]  # 1.5 cm outside the arm, on the side away from the chest
    whole = section_centres(body[j], np.array([0.0, 1.0, 0.0]), cloud, 1.0)[0]
    assert 0.07 < whole[0] < 0.14 and not inside_mask(whole[None], cloud, 1.0)[0]  # in the gap
    out = pull_inside(body, cloud)
    assert inside_mask(out[j:j + 1], cloud, 1.0)[0]
    assert abs(out[j, 0] - 0.17) < 0.02 and abs(out[j, 1] - body[j, 1]) < 0.01


def test_a_joint_whose_section_is_empty_goes_onto_the_surface_nearest_it():
    """A joint beside a limb's end, its bone pointing along the limb: the plane across the bone
    meets no point, so the joint goes to the nearest part of the surface, inside the limb."""
    cloud = cylinder()
    body = np.zeros((len(BODY_JOINTS), 3))
    body[:, 1] = np.linspace(-0.2, 0.2, len(BODY_JOINTS))
    j = PULLED[4]
    body[j] = [0.0, 0.34, 0.0]  # 4 cm past the cylinder's top cap
    out = pull_inside(body, cloud)
    assert inside_mask(out[j:j + 1], cloud, 1.0)[0]
    assert np.linalg.norm(out[j] - [0.0, 0.3, 0.0]) < 0.06

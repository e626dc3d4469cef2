"""The part classifier's labels and the move of secondary joints onto their part."""

import numpy as np
import torch
from scipy.spatial import cKDTree

from drive_core.rigging.parts import (MIN_JOINT_GAP, PART_NEIGHBOURS, SNAP_RADIUS, interior_points, part_targets,
                                     segment_vote, snap_to_parts, surface_neighbours)
from drive_core.skeleton import GROUPS

HAIR, CLOTH = GROUPS.index("hair"), GROUPS.index("cloth")


def test_a_point_belongs_to_the_group_of_its_heaviest_joint():
    skin_index = torch.tensor([[[0, 1, 2, 0], [2, 1, 0, 0], [1, 2, 0, 0]]])
    skin_weight = torch.tensor([[[0.3, 0.6, 0.1, 0.0], [0.2, 0.2, 0.6, 0.0], [0.5, 0.5, 0.0, 0.0]]])
    groups = torch.tensor([[0, HAIR, CLOTH]])  # joint 1 is hair, joint 2 cloth
    # point 0: joint 1 (hair); point 1: joint 0 (body); point 2: a tie goes to the first, joint 1
    assert part_targets(skin_index, skin_weight, groups).tolist() == [[HAIR, 0, HAIR]]


def _two_shells():
    """A skin sphere of radius 0.05 inside a hair cap of radius 0.08 (its upper half), 400 points
    each (canonical units: a head 0.1 across)."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(800, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    skin = d[:400]
    hair = d[400:].copy()
    hair[:, 1] = np.abs(hair[:, 1])
    points = np.concatenate([0.05 * skin, 0.08 * hair])
    labels = np.r_[np.zeros(400, np.int64), np.full(400, HAIR)]
    return points.astype(np.float32), labels


def _interior(points, labels):
    return interior_points(surface_neighbours(points), labels)


def test_a_hair_joint_under_the_scalp_moves_onto_the_hair_and_one_on_it_stays():
    points, labels = _two_shells()
    under = np.array([0.0, 0.045, 0.0])   # inside the head, below the top of the cap
    on = np.array([0.0, 0.08, 0.0])       # on the cap
    joints = np.stack([under, on])
    moved = snap_to_parts(joints, np.array([HAIR, HAIR]), points, labels, _interior(points, labels))
    _, near = cKDTree(points).query(moved, k=PART_NEIGHBOURS)
    assert (labels[near[0]] == HAIR).all()                    # now among hair points only
    assert np.linalg.norm(moved[0] - under) < 0.04            # the nearest such, not anywhere
    np.testing.assert_array_equal(moved[1], on.astype(np.float32))  # already on hair: untouched


def test_body_joints_and_joints_far_from_their_part_stay():
    points, labels = _two_shells()
    chin = np.array([0.0, -0.05, 0.0])                        # body joint among skin points
    far = np.array([0.0, -0.05 - SNAP_RADIUS - 0.05, 0.0])    # a hair joint far below any hair
    moved = snap_to_parts(np.stack([chin, far]), np.array([0, HAIR]), points, labels, _interior(points, labels))
    np.testing.assert_array_equal(moved, np.stack([chin, far]).astype(np.float32))


def test_a_character_with_no_points_of_the_group_keeps_its_joints():
    points, labels = _two_shells()
    joint = np.array([[0.0, 0.045, 0.0]])
    np.testing.assert_array_equal(snap_to_parts(joint, np.array([CLOTH]), points, labels, _interior(points, labels)), joint.astype(np.float32))


def test_a_region_of_one_colour_takes_the_label_most_of_its_points_have():
    rng = np.random.default_rng(1)
    points = rng.uniform(0, 0.2, size=(600, 3)).astype(np.float32)
    left = points[:, 0] < 0.1
    colors = np.where(left[:, None], [0.3, 0.2, 0.45], [0.95, 0.8, 0.7])   # hair colour | skin colour
    colors = colors + rng.normal(0, 0.005, size=colors.shape)                 # a little noise within each
    labels = np.where(left, HAIR, 0)
    flipped = rng.random(600) < 0.3                                           # 30% mislabelled each side
    noisy = np.where(flipped, np.where(left, CLOTH, HAIR), labels)
    np.testing.assert_array_equal(segment_vote(surface_neighbours(points), colors, noisy), labels)


def test_a_textured_surface_keeps_its_own_labels():
    rng = np.random.default_rng(2)
    points = rng.uniform(0, 0.2, size=(300, 3)).astype(np.float32)
    colors = rng.uniform(0, 1, size=(300, 3))                                 # no two neighbours alike
    labels = rng.integers(0, len(GROUPS), 300)
    np.testing.assert_array_equal(segment_vote(surface_neighbours(points), colors, labels), labels)


def test_two_joints_off_their_part_never_land_on_one_point():
    points, labels = _two_shells()
    twins = np.array([[0.0, 0.045, 0.0], [0.0005, 0.045, 0.0]])   # both under the scalp, side by side
    moved = snap_to_parts(twins, np.array([HAIR, HAIR]), points, labels, _interior(points, labels))
    assert np.linalg.norm(moved[0] - moved[1]) >= MIN_JOINT_GAP


def test_a_moved_joint_keeps_clear_of_the_kept_joints():
    points, labels = _two_shells()
    under = np.array([[0.0, 0.045, 0.0]])
    free = snap_to_parts(under, np.array([HAIR]), points, labels, _interior(points, labels))
    kept = free.copy()                                            # a kept joint where it would land
    moved = snap_to_parts(under, np.array([HAIR]), points, labels, _interior(points, labels), fixed=kept)
    assert np.linalg.norm(moved[0] - kept[0]) >= MIN_JOINT_GAP

"""The expected-IoU consensus of GSDiff's secondary samples, against hand-computed answers."""

import numpy as np
import torch

from drive_core.metrics import match_joints
from drive_core.rigging.consensus import consensus_joints, density_clusters, expected_iou_choice


def test_density_clusters_finds_each_blob_and_its_mean():
    rng = np.random.default_rng(0)
    a = np.array([0.0, 0.5, 0.0]) + rng.normal(0, 0.003, (20, 3))
    b = np.array([0.2, 0.9, 0.0]) + rng.normal(0, 0.003, (6, 3))
    lone = np.array([[-0.3, 0.1, 0.05]])
    centres, members = density_clusters(np.concatenate([b, lone, a]), 0.02)
    assert len(centres) == 3
    sizes = sorted(len(m) for m in members)
    assert sizes == [1, 6, 20]
    biggest = int(np.argmax([len(m) for m in members]))  # the densest seed comes first
    assert biggest == 0
    np.testing.assert_allclose(centres[0], a.mean(axis=0), atol=1e-12)
    assert sorted(np.concatenate(members).tolist()) == list(range(27))  # every point in one cluster


def test_density_clusters_of_nothing():
    centres, members = density_clusters(np.zeros((0, 3)), 0.02)
    assert centres.shape == (0, 3) and members == []


def test_expected_iou_choice_against_hand_computed_values():
    p = np.array([0.1, 0.9, 0.8])
    # sum p = 1.8: top 1 expects 2(0.9)/2.8 = 0.643, top 2 2(1.7)/3.8 = 0.895, all 2(1.8)/4.8 = 0.75
    assert expected_iou_choice(p, 0.0).tolist() == [1, 2]
    assert expected_iou_choice(p, 0.89).tolist() == [1, 2]
    assert expected_iou_choice(p, 0.9).tolist() == []  # 0.9 > 0.895: predict no joint
    # certain joints are all kept, whatever their number
    assert expected_iou_choice(np.ones(5), 0.0).tolist() == [0, 1, 2, 3, 4]
    assert expected_iou_choice(np.zeros(3), 0.0).tolist() == []


def _samples(spots, support, r=10, slots=6, jitter=0.002, seed=0):
    """r samples of `slots` slots: sample i places a slot at spots[j] when i < support[j]; the
    other slots copy the sample's first joint (the duplicates of duplicate-and-merge)."""
    rng = np.random.default_rng(seed)
    pos = np.zeros((r, slots, 3))
    exists = np.zeros((r, slots), dtype=bool)
    groups = np.zeros((r, slots), dtype=np.int64)
    for i in range(r):
        present = [j for j in range(len(spots)) if i < support[j]]
        for s in range(slots):
            if present:
                j = present[s] if s < len(present) else present[0]
                pos[i, s] = spots[j] + rng.normal(0, jitter, 3)
                exists[i, s] = True
                groups[i, s] = j % 3
    return torch.tensor(pos, dtype=torch.float32), torch.tensor(groups), torch.tensor(exists)


def test_consensus_keeps_the_joints_most_samples_agree_on():
    spots = np.array([[0.0, 0.9, 0.0], [0.1, 0.8, 0.0], [0.2, 0.7, 0.0], [-0.1, 0.6, 0.0]])
    pos, groups, exists = _samples(spots, support=[10, 8, 7, 1])
    surface = torch.tensor(spots, dtype=torch.float32)
    joints, joint_groups = consensus_joints(pos, groups, exists, surface, 0.025, 0.02, 3)
    # p = 1, .8, .7, .1; sum 2.6: top 3 expect 2(2.5)/5.6 = 0.893, all 4 2(2.6)/6.6 = 0.788
    pred, ref = match_joints(joints.numpy(), spots[:3], 0.01)
    assert len(joints) == 3 and len(pred) == 3
    assert joint_groups[pred].tolist() == [0, 1, 2]  # each joint keeps its slots' group


def test_consensus_drops_joints_off_the_surface_and_empty_characters():
    spots = np.array([[0.0, 0.9, 0.0], [0.1, 0.8, 0.0]])
    pos, groups, exists = _samples(spots, support=[10, 10])
    surface = torch.tensor(spots[:1], dtype=torch.float32)  # the second joint floats in the air
    joints, _ = consensus_joints(pos, groups, exists, surface, 0.025, 0.02, 3)
    assert len(joints) == 1 and np.linalg.norm(joints[0].numpy() - spots[0]) < 0.005

    # 7 of 10 samples say this character has no secondary joint: predicting none scores better
    pos, groups, exists = _samples(spots, support=[3, 3])
    joints, joint_groups = consensus_joints(pos, groups, exists, torch.tensor(spots, dtype=torch.float32),
                                            0.025, 0.02, 3)
    assert joints.shape == (0, 3) and joint_groups.shape == (0,)
    none = torch.zeros_like(exists)
    joints, _ = consensus_joints(pos, groups, none, torch.tensor(spots, dtype=torch.float32), 0.025, 0.02, 3)
    assert joints.shape == (0, 3)

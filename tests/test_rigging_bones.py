"""Bone connection: BoneFlow targets, the MST from the body tree, parents-first ordering,
secondary joint names and the boneflow training stage."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from drive_core.errors import DriveValueError
from drive_core.training.stages.boneflow import BoneFlowStage
from drive_core.rigging.boneflow import flow_targets
from drive_core.rigging.bones import connect, reindex_parents, topological_order
from drive_core.rigging.naming import secondary_names
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, GROUPS, Skeleton, group_from_name

torch.set_num_threads(1)

DATA = Path(__file__).resolve().parents[1] / "data" / "anime2400"
HAIR, CLOTH, ACCESSORY = (GROUPS.index(g) for g in ("hair", "cloth", "accessory"))
HEAD = BODY_JOINTS.index("J_Bip_C_Head")
NAME = re.compile(r"^(J_Sec_Hair\d+_\d{2,}|J_Sec_[LRC]_Skirt\d+_\d{2,}|J_Opt_[LRC]_Acc\d+_\d{2,})$")

#: A T-posed body (canonical, 1 tall) in BODY_JOINTS order.
BODY = np.array([
    [0.0, 0.54, 0.0], [0.0, 0.59, -0.02], [0.0, 0.62, -0.01], [0.0, 0.66, -0.01], [0.0, 0.84, 0.0],
    [0.0, 0.88, 0.01], [0.02, 0.80, 0.01], [0.10, 0.79, 0.0], [0.24, 0.79, 0.0], [0.38, 0.79, 0.0],
    [-0.02, 0.80, 0.01], [-0.10, 0.79, 0.0], [-0.24, 0.79, 0.0], [-0.38, 0.79, 0.0],
    [0.06, 0.54, -0.01], [0.09, 0.29, 0.01], [0.12, 0.04, 0.0], [0.12, 0.0, 0.07],
    [-0.06, 0.54, -0.01], [-0.09, 0.29, 0.01], [-0.12, 0.04, 0.0], [-0.12, 0.0, 0.07],
    [0.0, 1.0, 0.01], [0.48, 0.79, 0.0], [-0.48, 0.79, 0.0]])


def _with_flow(joints: np.ndarray, parents: np.ndarray, per_joint: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Points clustered tightly around every joint and their perfect flow (parent − joint)."""
    rng = np.random.default_rng(0)
    points = np.repeat(joints, per_joint, axis=0) + rng.normal(scale=0.002, size=(len(joints) * per_joint, 3))
    owner = np.repeat(np.arange(len(joints)), per_joint)
    flow = np.where((parents[owner] >= 0)[:, None], joints[np.maximum(parents[owner], 0)] - joints[owner], 0.0)
    return points, flow


def test_flow_targets_point_from_the_nearest_real_joint_to_its_parent():
    joints = torch.tensor([[[0.0, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 5]]] * 2)
    parents = torch.tensor([[-1, 0, 1, 2], [-1, 0, 1, -1]])
    counts = torch.tensor([4, 3])
    points = torch.tensor([[[0.1, 0, 0], [0, 1.1, 0], [1.2, 1, 0], [5, 5, 5.1]]] * 2)
    flow = flow_targets(points, joints, parents, counts)
    assert flow.shape == (2, 4, 3)
    expected = torch.tensor([[0.0, 0, 0], [0, -1, 0], [-1, 0, 0]])
    torch.testing.assert_close(flow[:, :3], expected.expand(2, 3, 3))
    torch.testing.assert_close(flow[0, 3], torch.tensor([-4.0, -4, -5]))  # joint 3 is real in row 0
    torch.testing.assert_close(flow[1, 3], torch.tensor([-1.0, 0, 0]))  # padding: nearest real is joint 2


def test_connect_keeps_the_body_tree_and_hangs_a_hair_chain_from_the_head():
    hair = np.array([[0.05, 0.98, -0.06], [0.06, 0.90, -0.08], [0.06, 0.82, -0.09]])
    joints = np.concatenate([BODY, hair])
    truth = np.array(BODY_PARENTS + (HEAD, 25, 26))
    groups = np.array([0] * 25 + [HAIR] * 3)
    points, flow = _with_flow(joints, truth)
    parents = connect(joints, groups, points, flow)
    assert parents.dtype == np.int64
    np.testing.assert_array_equal(parents[:25], BODY_PARENTS)
    np.testing.assert_array_equal(parents, truth)  # the head, not the closer HeadTop_End


def test_flow_decides_where_distance_is_ambiguous():
    roots = np.array([[-0.03, 0.98, -0.06], [0.03, 0.98, -0.06]])
    tip = np.array([[0.0, 0.90, -0.08]])  # as far from either root
    joints = np.concatenate([BODY, roots, tip])
    groups = np.array([0] * 25 + [HAIR] * 3)
    for root in (25, 26):
        truth = np.array(BODY_PARENTS + (HEAD, HEAD, root))
        points, flow = _with_flow(joints, truth)
        assert connect(joints, groups, points, flow)[27] == root


def test_connect_recovers_most_dataset_parents_from_true_flow():
    if not (DATA / "manifest.json").exists():
        pytest.skip(f"{DATA} is absent")
    from drive_core.training.batches import make_batch
    from drive_core.training.trainset import load_trainset

    ts = load_trainset(DATA, progress=False)
    rows = ts.indices("val")[:8]
    b = make_batch(ts.arrays, rows)
    flow = flow_targets(b["points"], b["joints"], b["parents"], b["joint_count"]).numpy()
    right = total = 0
    for i in range(len(rows)):
        n = int(b["joint_count"][i])
        parents = connect(b["joints"][i, :n].numpy(), b["groups"][i, :n].numpy(), b["points"][i].numpy(), flow[i])
        right += int((parents[25:] == b["parents"][i, 25:n].numpy()).sum())
        total += n - 25
        order = topological_order(parents)
        names = [*BODY_JOINTS, *secondary_names(parents, b["groups"][i, :n].numpy(), b["joints"][i, :n].numpy())]
        Skeleton(tuple(names[k] for k in order), reindex_parents(parents, order), b["joints"][i, :n].numpy()[order],
                 tuple(GROUPS[g] for g in b["groups"][i, :n].numpy()[order]))  # a valid rig skeleton
    assert total > 0 and right / total > 0.9


def test_topological_order_puts_parents_first():
    parents = np.array([-1, 3, 0, 4, 0, 1])
    order = topological_order(parents)
    assert sorted(order) == list(range(6))
    new = reindex_parents(parents, order)
    assert all(-1 <= new[k] < k for k in range(6))
    np.testing.assert_array_equal(np.where(new >= 0, order[np.maximum(new, 0)], -1), parents[order])
    ordered = np.array([-1, 0, 0, 1, 3])
    np.testing.assert_array_equal(topological_order(ordered), np.arange(5))
    with pytest.raises(DriveValueError, match="cycle"):
        topological_order(np.array([-1, 2, 1]))


def test_secondary_names_are_unique_vroid_names_by_chain_and_depth():
    hair = [[0.02, 0.98, 0.06], [0.02, 0.90, 0.07], [0.02, 0.82, 0.07],  # front strand
            [0.05, 0.98, -0.06], [0.06, 0.90, -0.08], [0.07, 0.82, -0.09],  # back strand...
            [0.04, 0.82, -0.10]]                                              # ...forking at depth 2
    cloth = [[0.12, 0.52, 0.0], [0.14, 0.42, 0.0], [-0.12, 0.52, 0.0], [0.0, 0.52, 0.1]]
    acc = [[0.0, 0.52, -0.1], [0.0, 0.45, -0.15]]
    joints = np.concatenate([BODY, hair, cloth, acc])
    parents = np.array(BODY_PARENTS + (HEAD, 25, 26, HEAD, 28, 29, 29, 0, 32, 0, 0, 0, 36))
    groups = np.array([0] * 25 + [HAIR] * 7 + [CLOTH] * 4 + [ACCESSORY] * 2)
    names = secondary_names(parents, groups, joints)
    assert names == ["J_Sec_Hair1_01", "J_Sec_Hair2_01", "J_Sec_Hair3_01",
                     "J_Sec_Hair1_02", "J_Sec_Hair2_02", "J_Sec_Hair3_02", "J_Sec_Hair3_03",
                     "J_Sec_L_Skirt1_01", "J_Sec_L_Skirt2_01", "J_Sec_R_Skirt1_01", "J_Sec_C_Skirt1_01",
                     "J_Opt_C_Acc1_01", "J_Opt_C_Acc2_01"]
    assert all(group_from_name(n) == GROUPS[g] for n, g in zip(names, groups[25:]))
    # the same joints stored in another order get the same names
    perm = np.concatenate([np.arange(25), 25 + np.random.default_rng(1).permutation(len(joints) - 25)])
    inverse = np.argsort(perm)
    shuffled = secondary_names(np.where(parents[perm] >= 0, inverse[np.maximum(parents[perm], 0)], -1),
                               groups[perm], joints[perm])
    assert shuffled == [names[k - 25] for k in perm[25:]]


def test_secondary_names_stay_unique_on_dense_random_trees():
    rng = np.random.default_rng(2)
    n = 120
    parents = np.array(BODY_PARENTS + tuple(int(rng.integers(0, 25 + k)) for k in range(n)))
    groups = np.array([0] * 25 + list(rng.integers(1, 4, size=n)))
    names = secondary_names(parents, groups, rng.uniform(-0.3, 1.0, size=(25 + n, 3)))
    assert len(names) == n and len(set(names)) == n and all(NAME.match(x) for x in names)


def test_boneflow_stage_learns_on_real_rows():
    if not (DATA / "manifest.json").exists():
        pytest.skip(f"{DATA} is absent")
    from drive_core.training.batches import make_batch
    from drive_core.rigging.features import Encoders
    from drive_core.training.trainset import load_trainset

    torch.manual_seed(0)
    ts = load_trainset(DATA, progress=False)
    batch = make_batch(ts.arrays, ts.indices("train")[:8])
    keep = 256  # a farthest-point prefix of each row's points, for speed
    batch.update(points=batch["points"][:, :keep], colors=batch["colors"][:, :keep], uv=batch["uv"][:, :, :keep])
    stage = BoneFlowStage()
    model = stage.build({}, Encoders())
    assert not any(p.requires_grad for p in model.encoders.parameters())
    params = [p for p in model.parameters() if p.requires_grad]
    assert params and all(any(p is q for q in model.head.parameters()) for p in params)
    opt = torch.optim.Adam(params, lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    losses = []
    model.train()
    assert not model.encoders.training
    for _ in range(30):
        loss = stage.loss(model, batch, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.6 * losses[0] and np.mean(losses[-5:]) < np.mean(losses[:5])

    with torch.no_grad():
        metrics = stage.validate(model, batch)
    assert len(metrics["flow_error"]) == 8 and all(np.isfinite(metrics["flow_error"]))
    with_secondary = int((batch["joint_count"] > 25).sum())
    assert len(metrics["parent_accuracy"]) == with_secondary
    assert all(0.0 <= a <= 1.0 for a in metrics["parent_accuracy"])

"""Skinning: bone distances, S_init, candidate targets, SkinNet rows for arbitrary points, the
loss on real rows and the skin training stage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from drive_core.metrics import skin_scores
from drive_core.rigging.features import Encoders
from drive_core.training.stages.skinning import SkinStage
from drive_core.rigging.skinning import (OVERSHOOT_WEIGHT, PointProjection, SkinNet, bone_distances, bone_segments,
                                         candidate_bones, candidate_cells, candidate_targets, distance_skin,
                                         initial_weights,
                                         nearest_bones, point_features, skin_loss, skin_points, smoothness, top4)

torch.set_num_threads(1)

DATA = Path(__file__).resolve().parents[1] / "data" / "anime2400"
#: S_init's L1 over val rows 0-15 of anime2400 measures 0.641 (uniform weights over the same
#: candidates: 1.572); the bound leaves room for small changes of the data or the sampling.
S_INIT_L1_BOUND = 0.70

#: A two-bone arm: shoulder -> elbow -> wrist (a leaf) along +X.
ARM = torch.tensor([[0.0, 1.0, 0.0], [0.3, 1.0, 0.0], [0.6, 1.0, 0.0]])
ARM_PARENTS = torch.tensor([-1, 0, 1])


def _trainset():
    if not (DATA / "manifest.json").exists():
        pytest.skip(f"{DATA} holds no dataset")
    from drive_core.training.trainset import load_trainset

    return load_trainset(DATA, progress=False)


def _dense(index: torch.Tensor, weight: torch.Tensor, joints: int) -> np.ndarray:
    out = np.zeros((len(index), joints))
    np.add.at(out, (np.repeat(np.arange(len(index)), index.shape[1]), index.numpy().ravel()),
              weight.numpy().astype(np.float64).ravel())
    return out


def test_bone_distances_match_hand_computed_values():
    # joint 0 has two children (bones along +X and +Z), joint 1 one (along +Y), joint 2 is a leaf
    joints = torch.tensor([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 1]])
    parents = torch.tensor([-1, 0, 1, 0])
    points = torch.tensor([[0.5, 0.5, 0], [-1, 0, 0], [1, 2, 1], [0, 0.5, 0.5], [2, 0, 0]])
    r2, r5 = math.sqrt(2), math.sqrt(5)
    expected = torch.tensor([
        [0.5, 0.5, math.sqrt(0.5), math.sqrt(1.5)],
        [1.0, 2.0, r5, r2],
        [r5, r2, r2, r5],
        [0.5, math.sqrt(1.25), math.sqrt(1.5), math.sqrt(0.5)],
        [1.0, 1.0, r2, r5],
    ])
    torch.testing.assert_close(bone_distances(points, joints, parents), expected)
    # the skinning distance adds how far a point lies past a segment's end: (2, 0, 0) is 1 past 0 -> 1
    assert float(bone_distances(points, joints, parents, overshoot=1.0)[4, 0]) == pytest.approx(2.0)


def test_initial_weights_pick_the_bone_under_each_point_of_an_arm():
    points = torch.tensor([[0.1, 1.02, 0.0],   # on the upper arm
                           [0.45, 0.98, 0.0],  # on the forearm
                           [0.32, 1.0, 0.01],  # just past the elbow
                           [0.65, 1.0, 0.0]])  # past the wrist, a leaf
    index, s_init = initial_weights(points, ARM, ARM_PARENTS)
    assert index.shape == s_init.shape == (4, 3)  # k is capped at the joint count
    assert index.dtype == torch.int64 and s_init.dtype == torch.float32
    torch.testing.assert_close(s_init.sum(1), torch.ones(4))
    assert index[:, 0].tolist() == [0, 1, 1, 2]
    assert (s_init[:, 0] > 0.5).all()


def test_distance_skin_is_s_init_softmax_over_the_skinning_distance_in_chunks():
    """softmax(-d / tau) over the arm's three bones by hand (d: the skinning distance, here the
    perpendicular distance plus the overshoot past a bone's end), padded to four columns; the
    same rows whatever the chunk size."""
    from drive_core.rigging.skinning import SIMILARITY_TEMPERATURE

    points = torch.tensor([[0.1, 1.01, 0.0], [0.3, 1.0, 0.005], [0.65, 1.0, 0.0]])
    index, weight = distance_skin(points, ARM, ARM_PARENTS)
    assert index.shape == weight.shape == (3, 4) and index.dtype == np.int32 and weight.dtype == np.float32
    d = np.array([[0.01, np.hypot(0.2, 0.01), np.hypot(0.5, 0.01)],   # upper arm, forearm, wrist point
                  [0.005, 0.005, np.hypot(0.3, 0.005)],                      # at the elbow: a tie of the two bones
                  [0.35 + 0.35 * OVERSHOOT_WEIGHT, 0.05 + 0.05 * OVERSHOOT_WEIGHT, 0.05]])
    expected = np.exp(-(d - d.min(1, keepdims=True)) / SIMILARITY_TEMPERATURE)
    expected /= expected.sum(1, keepdims=True)
    dense = np.zeros((3, 3))
    np.add.at(dense, (np.repeat(np.arange(3), 4), index.ravel()), weight.ravel())
    np.testing.assert_allclose(dense, expected, atol=1e-5)
    for chunk in (1, 2):
        np.testing.assert_array_equal(distance_skin(points, ARM, ARM_PARENTS, chunk=chunk)[1], weight)


def test_candidate_targets_renormalise_the_mass_on_the_candidates():
    index = torch.tensor([[3, 1], [5, 6]])
    skin_index = torch.tensor([[1, 3, 7, 0], [1, 2, 0, 0]])
    skin_weight = torch.tensor([[0.3, 0.3, 0.4, 0.0], [0.5, 0.5, 0.0, 0.0]])
    target = candidate_targets(index, skin_index, skin_weight)
    torch.testing.assert_close(target, torch.tensor([[0.5, 0.5], [0.0, 0.0]]))  # no mass on row 1's candidates


def test_smoothness_compares_rows_over_all_joints():
    index = torch.tensor([[0, 1], [1, 2]])
    weights = torch.tensor([[0.5, 0.5], [1.0, 0.0]])
    # S_0 = (0.5, 0.5, 0), S_1 = (0, 1, 0): |S_0 - S_1| = sqrt(0.5)
    value = smoothness(weights, index, torch.tensor([[1], [0]]))
    assert float(value) == pytest.approx(math.sqrt(0.5), abs=1e-5)


def test_top4_pads_rows_of_small_skeletons():
    index, weight = top4(torch.tensor([[2, 0]]), torch.tensor([[0.6, 0.2]]))
    assert index.tolist() == [[2, 0, 0, 0]]
    torch.testing.assert_close(weight, torch.tensor([[0.75, 0.25, 0.0, 0.0]]))


def test_skin_points_gives_valid_rows_for_points_beyond_the_sampled_ones():
    gen = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    encoders = Encoders(channels=32).eval()
    samples = torch.rand((1, 128, 3), generator=gen) * torch.tensor([0.8, 1.0, 0.3]) - torch.tensor([0.4, 0, 0.15])
    uv = torch.rand((1, 4, 128, 2), generator=gen) * 2 - 1
    with torch.no_grad():
        enc = encoders(samples, torch.rand((1, 128, 3), generator=gen),
                       torch.randint(0, 256, (1, 4, 64, 64, 3), generator=gen, dtype=torch.uint8), uv)
    net = SkinNet(channels=32).eval()
    torch.nn.init.normal_(net.score[-1].weight, std=1.0, generator=gen)  # not just S_init
    joints = torch.tensor([[0.0, 0.5, 0], [0, 0.9, 0], [0.3, 0.8, 0], [-0.3, 0.8, 0], [0.1, 0.0, 0]])
    parents, groups = torch.tensor([-1, 0, 1, 1, 0]), torch.tensor([0, 0, 2, 2, 1])
    n = 1000
    points = torch.rand((n, 3), generator=gen) * torch.tensor([0.8, 1.0, 0.3]) - torch.tensor([0.4, 0, 0.15])
    point_uv = torch.rand((4, n, 2), generator=gen) * 2 - 1
    index, weight = skin_points(net, enc, joints, parents, groups, points, point_uv, chunk=300)
    assert index.shape == weight.shape == (n, 4)
    assert index.dtype == np.int32 and weight.dtype == np.float32
    assert index.min() >= 0 and index.max() < len(joints)
    assert weight.min() >= 0
    np.testing.assert_allclose(weight.sum(1), 1.0, atol=1e-5)
    whole = skin_points(net, enc, joints, parents, groups, points, point_uv, chunk=n)
    np.testing.assert_array_equal(whole[0], index)
    np.testing.assert_allclose(whole[1], weight, atol=1e-5)
    # the chunks on two threads of one torch thread each: the rows of one thread, threads restored
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        alone = skin_points(net, enc, joints, parents, groups, points, point_uv, chunk=300)
        torch.set_num_threads(2)
        pooled = skin_points(net, enc, joints, parents, groups, points, point_uv, chunk=300)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(pooled[0], alone[0])
    np.testing.assert_array_equal(pooled[1], alone[1])
    # a skeleton with fewer than 4 joints still gives 4 slots
    small_index, small_weight = skin_points(net, enc, ARM, ARM_PARENTS, torch.zeros(3, dtype=torch.long),
                                            points[:10], point_uv[:, :10])
    assert small_index.max() < 3
    np.testing.assert_allclose(small_weight.sum(1), 1.0, atol=1e-5)


def _skinning_distance_twin(points: np.ndarray, joints: np.ndarray, parents: np.ndarray):
    """numpy twin of the skinning distance (float64, one point and segment at a time) -> (N, J)
    distance of each point to each joint's bone, (N, J) the lowest-numbered segment reaching it
    (bone_segments' numbering) and (N, J, 3) the nearest point of that segment."""
    children = [[c for c in range(len(parents)) if parents[c] == j] for j in range(len(parents))]
    segments = [(int(parents[c]), c) for c in range(len(parents)) if parents[c] >= 0]
    segments += [(j, j) for j in range(len(parents)) if not children[j]]
    out = np.full((len(points), len(joints)), np.inf)
    best = np.zeros((len(points), len(joints)), dtype=np.int64)
    foot = np.zeros((len(points), len(joints), 3))
    for i, p in enumerate(points.astype(np.float64)):
        for s, (a, b) in enumerate(segments):
            pa, ab = p - joints[a], (joints[b] - joints[a]).astype(np.float64)
            length2 = float(ab @ ab)
            u = float(pa @ ab) / length2 if length2 > 0 else 0.0
            t = min(max(u, 0.0), 1.0)
            d = np.linalg.norm(pa - t * ab) + OVERSHOOT_WEIGHT * max(u - 1.0, 0.0) * np.sqrt(length2)
            if d < out[i, a]:
                out[i, a], best[i, a], foot[i, a] = d, s, joints[a] + t * ab
    return out, best, foot


def test_nearest_bones_match_a_numpy_twin_on_a_branching_skeleton():
    """Hips with three children and a head with four (each joint's minimum over several segments),
    leaves, points all around: the candidates are the k smallest twin distances, nearest first,
    and each candidate's offset reaches the nearest point of the twin's nearest segment."""
    gen = np.random.default_rng(3)
    joints = np.array([[0, 0.5, 0], [0, 0.8, 0], [0.15, 0.45, 0], [-0.15, 0.45, 0], [0.15, 0.05, 0],
                       [-0.15, 0.05, 0], [0, 0.95, 0], [0.05, 1.0, -0.05], [-0.05, 1.0, -0.05],
                       [0.08, 0.9, -0.08], [-0.08, 0.9, -0.08], [0.1, 0.8, -0.1]], dtype=np.float32)
    parents = np.array([-1, 0, 0, 0, 2, 3, 1, 6, 6, 6, 6, 9])
    points = (gen.random((300, 3)) * [0.5, 1.1, 0.3] - [0.25, 0.0, 0.15]).astype(np.float32)
    twin, segment, foot = _skinning_distance_twin(points, joints, parents)
    assert set(segment[:, 0]) == {0, 1, 2} and len(set(segment[:, 6])) == 4  # several segments compete
    c = nearest_bones(torch.from_numpy(points), torch.from_numpy(joints), torch.from_numpy(parents), k=5)
    order = np.argsort(twin, axis=1, kind="stable")[:, :5]
    np.testing.assert_allclose(c.distance.numpy(), np.take_along_axis(twin, order, 1), atol=1e-5)
    np.testing.assert_array_equal(c.index.numpy(), order)
    rows = np.arange(len(points))[:, None]
    np.testing.assert_allclose(c.offset.numpy(), foot[rows, order] - points[:, None], atol=1e-5)
    np.testing.assert_allclose(c.joint_offset.numpy(), joints[order] - points[:, None], atol=1e-6)
    torch.testing.assert_close(bone_distances(torch.from_numpy(points), torch.from_numpy(joints),
                                              torch.from_numpy(parents), overshoot=OVERSHOOT_WEIGHT),
                               torch.from_numpy(twin).float(), atol=1e-5, rtol=0)


def test_nearest_bones_measure_only_bones_that_can_win_and_agree_with_all_bones():
    """A dense skeleton (a trunk and 24 hair-like chains on a small head) and points over the
    whole figure: candidate_bones leaves most bones out of most cubes, and the candidates still
    are the k smallest of the distances to every bone (bone_distances, no pruning), ties aside."""
    gen = np.random.default_rng(7)
    trunk = np.array([[0, 0.1 * i, 0] for i in range(10)], dtype=np.float64)
    chains, parents = [trunk], [-1] + list(range(9))
    for c in range(24):
        angle = 2 * math.pi * c / 24
        root = len(np.concatenate(chains))
        tip = [0.9, 0.9, 0.85, 0.8]
        chains.append(np.array([[0.08 * math.cos(angle) * (1 + i), tip[i], 0.08 * math.sin(angle) * (1 + i)]
                                for i in range(4)]))
        parents += [9] + [root + i for i in range(3)]
    joints = torch.from_numpy(np.concatenate(chains).astype(np.float32))
    parents = torch.tensor(parents)
    points = torch.from_numpy((gen.random((6000, 3)) * [0.8, 1.0, 0.8] - [0.4, 0.0, 0.4]).astype(np.float32))
    c = nearest_bones(points, joints, parents, k=8)
    every = bone_distances(points, joints, parents, overshoot=OVERSHOOT_WEIGHT)
    best, _ = torch.topk(every, 8, dim=1, largest=False)
    torch.testing.assert_close(c.distance, best, atol=1e-5, rtol=0)
    torch.testing.assert_close(every.gather(1, c.index), c.distance, atol=1e-5, rtol=0)
    assert len(set(c.index[0].tolist())) == 8
    start, end = bone_segments(parents)
    _, centres, radius = candidate_cells(points)
    kept = candidate_bones(centres, radius, joints, start, end, 8)
    assert kept.float().mean() < 0.5  # most (cube, bone) pairs are never measured


def test_point_projection_equals_the_projection_of_the_point_features():
    """PointProjection rearranges SkinNet's per-point projection by linearity: it must give
    net.point(point_features(...)) for any encoder output and points."""
    gen = torch.Generator().manual_seed(1)
    torch.manual_seed(1)
    encoders = Encoders(channels=32).eval()
    samples = torch.rand((1, 200, 3), generator=gen) - 0.5
    with torch.no_grad():
        enc = encoders(samples, torch.rand((1, 200, 3), generator=gen),
                       torch.randint(0, 256, (1, 4, 64, 64, 3), generator=gen, dtype=torch.uint8),
                       torch.rand((1, 4, 200, 2), generator=gen) * 2 - 1)
        net = SkinNet(channels=32).eval()
        torch.nn.init.normal_(net.point[0].weight, std=0.2, generator=gen)
        torch.nn.init.normal_(net.point[0].bias, std=0.5, generator=gen)
        points = torch.rand((500, 3), generator=gen) - 0.5
        uv = torch.rand((4, 500, 2), generator=gen) * 2.4 - 1.2  # some outside the views (border padding)
        direct = net.point(point_features(enc, points[None], uv[None])[0])
        torch.testing.assert_close(PointProjection(net.point, enc)(points, uv), direct, atol=2e-5, rtol=1e-5)


def test_s_init_l1_on_real_rows_is_well_below_uniform_weights():
    ts = _trainset()
    a = ts.arrays
    init, uniform = [], []
    for r in ts.indices("val")[:16]:
        n = int(a["joint_count"][r])
        points = torch.from_numpy(a["points"][r])
        index, s_init = initial_weights(points, torch.from_numpy(a["joints"][r, :n]),
                                        torch.from_numpy(a["parents"][r, :n].astype(np.int64)))
        ref = _dense(torch.from_numpy(a["skin_index"][r].astype(np.int64)),
                     torch.from_numpy(a["skin_weight"][r].astype(np.float32)), n)
        init.append(skin_scores(_dense(*top4(index, s_init), n), ref).l1)
        uniform.append(skin_scores(_dense(index, torch.full(index.shape, 1.0 / index.shape[1]), n), ref).l1)
    assert np.mean(init) < S_INIT_L1_BOUND
    assert np.mean(init) < np.mean(uniform) - 0.5


def test_skin_stage_loss_decreases_on_real_rows_with_frozen_encoders():
    ts = _trainset()
    from drive_core.training.batches import make_batch

    batch = make_batch(ts.arrays, ts.indices("train")[:8])
    # a farthest-point prefix of each row is itself a farthest-point sample: keep the test fast
    points = 256
    for key in ("points", "colors", "skin_index", "skin_weight"):
        batch[key] = batch[key][:, :points]
    batch["uv"] = batch["uv"][:, :, :points]
    torch.manual_seed(0)
    stage = SkinStage()
    model = stage.build({}, Encoders())
    assert not any(p.requires_grad for p in model.encoders.parameters())
    model.train()
    assert not model.encoders.training

    scores = stage.validate(model, batch)
    assert set(scores) == {"l1", "l1_init", "l1_nearest", "precision", "recall"}
    assert all(len(v) == 8 for v in scores.values())
    np.testing.assert_allclose(scores["l1"], scores["l1_init"], atol=1e-6)  # an untrained head is S_init

    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=3e-3)
    losses = []
    for _ in range(30):
        loss = stage.loss(model, batch, torch.Generator().manual_seed(0))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert all(math.isfinite(v) for v in losses)
    assert np.mean(losses[-5:]) < 0.9 * losses[0]


def test_skin_loss_is_lowest_at_the_target():
    target = torch.tensor([[0.7, 0.3, 0.0], [0.0, 1.0, 0.0]])
    index = torch.tensor([[0, 1, 2], [0, 1, 2]])
    neighbours = torch.tensor([[1], [0]])
    at_target = skin_loss(torch.log(target + 1e-9), index, target, neighbours)
    for logits in (torch.zeros(2, 3), torch.tensor([[0.0, 0.0, -9.0], [0.0, 2.0, 0.0]])):
        assert float(skin_loss(logits, index, target, neighbours)) > float(at_target)

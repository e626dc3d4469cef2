"""GSDiff's parts: the noise schedule and sampler, eq. 2's kNN gather, the slot targets of the
'other' model, the mirror augmentation and the rigger's inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drive_core.training.batches import BODY_MIRROR, make_batch, mirror_batch
from drive_core.rigging.diffusion import NoiseSchedule
from drive_core.rigging.features import Encoders, inverse_distance_features
from drive_core.rigging.gsdiff import (BODY_COUNT, SLOTS, Denoiser, DenoiserConfig, attention, merge_slots,
                                       pair_slots, slot_targets, to_canonical, to_normalised)
from drive_core.rigging.predictors import repeat_encoded
from drive_core.rigging.inputs import view_coordinates
from drive_core.training.trainset import canonical_order, load_trainset
from drive_core.skeleton import BODY_JOINTS, Skeleton

torch.set_num_threads(1)


def test_schedule_is_monotone_and_noise_is_standard():
    s = NoiseSchedule()
    ab = s.alpha_bar(torch.arange(s.timesteps))
    assert ab[0] > 0.999 and ab[-1] < 1e-3 and bool((ab[1:] <= ab[:-1]).all())
    x0 = torch.zeros(20000, 3)
    xt = s.add_noise(x0, torch.full((20000,), s.timesteps - 1), torch.randn(20000, 3, generator=torch.Generator().manual_seed(0)))
    assert abs(float(xt.std()) - 1.0) < 0.02


@pytest.mark.parametrize("steps", [1, 3, 10, 50])
def test_sampler_with_an_exact_denoiser_returns_its_answer(steps):
    """With a denoiser that knows x0, every DDIM path ends exactly there, whatever the step count."""
    s = NoiseSchedule()
    target = torch.tensor([[[0.1, -0.2, 0.3], [0.5, 0.0, -0.4]]])
    calls = []

    def denoise(x, t):
        calls.append(int(t[0]))
        return target.expand_as(x)

    out = s.sample(denoise, (1, 2, 3), steps, torch.Generator().manual_seed(1))
    assert torch.allclose(out, target, atol=1e-6)
    assert len(calls) == steps and calls[0] == s.timesteps - 1 and (steps == 1 or calls[-1] == 0)


def test_ddim_step_keeps_the_implied_noise():
    s = NoiseSchedule()
    x0, eps = torch.randn(4, 3), torch.randn(4, 3)
    xt = s.add_noise(x0, torch.full((4,), 700), eps)
    xn = s.step(xt, x0, 700, 300)
    assert torch.allclose(xn, s.add_noise(x0, torch.full((4,), 300), eps), atol=1e-5)


def test_inverse_distance_gather_matches_numpy():
    rng = np.random.default_rng(0)
    pts, feats, q = rng.random((1, 50, 3)), rng.random((1, 50, 5)), rng.random((1, 7, 3))
    got = inverse_distance_features(torch.tensor(q), torch.tensor(pts), torch.tensor(feats), k=4, eps=1e-3).numpy()
    for i in range(7):
        d = np.linalg.norm(pts[0] - q[0, i], axis=1)
        nn = np.argsort(d)[:4]
        w = 1 / (d[nn] + 1e-3)
        np.testing.assert_allclose(got[0, i], (feats[0, nn] * (w / w.sum())[:, None]).sum(0), rtol=1e-6)


def test_slot_targets_hold_every_real_joint_and_copies():
    joints = torch.zeros(2, 40, 3)
    joints[0, 25:31] = torch.rand(6, 3)
    groups = torch.zeros(2, 40, dtype=torch.long)
    groups[0, 25:31] = torch.tensor([1, 1, 2, 2, 3, 1])
    counts = torch.tensor([31, 25])
    values, g, exists = slot_targets(joints, groups, counts, torch.Generator().manual_seed(0))
    assert values.shape == (2, SLOTS, 4) and bool(exists[0].all()) and not bool(exists[1].any())
    pos = to_canonical(values[0, :, :3])
    gap = (pos[:, None] - joints[0, 25:31][None]).norm(dim=-1)
    assert float(gap.min(1).values.max()) < 1e-6          # every slot is one of the joints
    owner = gap.argmin(1)
    assert set(owner.tolist()) == set(range(6))            # and every joint has a slot
    assert g[0].tolist() == (groups[0, 25:31][owner] - 1).tolist()
    assert bool((values[0, :, 3] == 1).all()) and bool((values[1, :, 3] == -1).all())


def test_noise_pairing_is_a_minimum_cost_permutation():
    gen = torch.Generator().manual_seed(1)
    joints = torch.zeros(1, 160, 3)
    joints[0, 25:125] = torch.rand(100, 3, generator=gen)
    values, g, e = slot_targets(joints, torch.ones(1, 160, dtype=torch.long), torch.tensor([125]), gen)
    noise = torch.randn(values.shape, generator=gen)
    pv, pg, pe = pair_slots(values, g, e, noise)
    key = lambda v: sorted(map(tuple, v[0].tolist()))
    assert key(pv) == key(values)                          # the same multiset of targets
    cost = lambda v: float(((noise[0, :, :3] - v[0, :, :3]) ** 2).sum())
    assert cost(pv) <= cost(values)
    swapped = pv.clone()
    swapped[0, [0, 1]] = pv[0, [1, 0]]
    assert cost(pv) <= cost(swapped) + 1e-9


def test_set_loss_scores_each_slot_against_the_joint_it_heads_for():
    """An estimate holding every target, in another slot order, costs nothing under the set loss
    (positions and existence; the group term is small with confident logits), while the plain
    per-slot loss of the same estimate is large."""
    from drive_core.rigging.gsdiff import other_loss, set_loss

    gen = torch.Generator().manual_seed(2)
    joints = torch.zeros(1, 90, 3)
    joints[0, 25:85] = torch.rand(60, 3, generator=gen)
    groups = torch.randint(1, 4, (1, 90), generator=gen)
    values, g, e = slot_targets(joints, groups, torch.tensor([85]), gen)
    perm = torch.randperm(SLOTS, generator=gen)
    estimate = values[:, perm]
    logits = torch.nn.functional.one_hot(g[:, perm], 3).float() * 20
    assert float(set_loss(estimate, logits, values, g, e)) < 1e-3
    assert float(other_loss(estimate, logits, values, g, e)) > 0.1
    moved = estimate.clone()
    moved[0, :, 0] += 0.1  # and it still measures how far the estimate is
    assert float(set_loss(moved, logits, values, g, e)) > 0.02


def test_merge_slots_joins_copies_only():
    pos = torch.tensor([[0.0, 0.0, 0.0], [0.004, 0.0, 0.0], [0.1, 0.0, 0.0]])
    merged, grp = merge_slots(pos, torch.tensor([0, 0, 1]))
    assert merged.shape == (2, 3) and torch.allclose(merged[0], torch.tensor([0.002, 0.0, 0.0]))
    assert grp.tolist() == [0, 1]
    supported, grp = merge_slots(pos, torch.tensor([0, 0, 1]), min_support=2)  # the lone slot is dropped
    assert supported.shape == (1, 3) and torch.allclose(supported[0], merged[0]) and grp.tolist() == [0]


def test_other_denoiser_is_permutation_equivariant():
    torch.manual_seed(0)
    enc = Encoders()
    den = Denoiser(DenoiserConfig("other", width=32, layers=2)).eval()
    torch.nn.init.normal_(den.out.weight)
    e = enc(torch.rand(1, 128, 3), torch.rand(1, 128, 3), torch.randint(0, 255, (1, 4, 64, 64, 3), dtype=torch.uint8),
            torch.rand(1, 4, 128, 2) * 2 - 1)
    x = torch.randn(1, 10, 4)
    perm = torch.randperm(10)
    with torch.no_grad():
        a, la = den(x, torch.tensor([500]), e)
        b, lb = den(x[:, perm], torch.tensor([500]), e)
    assert torch.allclose(a[:, perm], b, atol=1e-5) and torch.allclose(la[:, perm], lb, atol=1e-5)


def test_attention_is_the_layers_own_multi_head_attention():
    torch.manual_seed(2)
    layer = torch.nn.MultiheadAttention(32, 4, batch_first=True).eval()
    x, memory = torch.randn(3, 7, 32), torch.randn(3, 11, 32)
    with torch.no_grad():
        torch.testing.assert_close(attention(layer, x), layer(x, x, x, need_weights=False)[0], atol=1e-6, rtol=1e-5)
        torch.testing.assert_close(attention(layer, x, memory), layer(x, memory, memory, need_weights=False)[0],
                                   atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("kind", ["body", "other"])
def test_samples_sharing_one_encoding_match_a_repeated_encoding(kind):
    """R samples of each of B characters given the B encodings once (as the sampler does) get what
    they get from the encodings repeated R times (as training batches them)."""
    torch.manual_seed(0)
    enc = Encoders(channels=32)
    den = Denoiser(DenoiserConfig(kind, width=32, layers=2, feature_channels=32)).eval()
    torch.nn.init.normal_(den.out.weight)
    b, r = 2, 3
    e = enc(torch.rand(b, 128, 3), torch.rand(b, 128, 3), torch.randint(0, 255, (b, 4, 64, 64, 3), dtype=torch.uint8),
            torch.rand(b, 4, 128, 2) * 2 - 1)
    x = torch.randn(b * r, BODY_COUNT if kind == "body" else 10, 3 if kind == "body" else 4)
    t = torch.tensor([900, 900, 900, 20, 20, 20])
    with torch.no_grad():
        shared, repeated = den(x, t, e), den(x, t, repeat_encoded(e, r))
    if kind == "other":  # (v, group logits)
        torch.testing.assert_close(shared[1], repeated[1], atol=1e-5, rtol=1e-5)
        shared, repeated = shared[0], repeated[0]
    torch.testing.assert_close(shared, repeated, atol=1e-5, rtol=1e-5)


def test_local_condition_makes_the_denoiser_see_the_geometry_near_each_joint():
    """Moving the points near one joint changes that joint's prediction more than the others'."""
    torch.manual_seed(0)
    enc = Encoders()
    den = Denoiser(DenoiserConfig("body", width=32, layers=1)).eval()
    torch.nn.init.normal_(den.out.weight)  # trained-like output layer (it starts at zero)
    pts = torch.rand(1, 256, 3)
    cols = torch.rand(1, 256, 3)
    views = torch.zeros(1, 4, 64, 64, 3, dtype=torch.uint8)
    uv = torch.zeros(1, 4, 256, 2)
    x = to_normalised(torch.rand(1, BODY_COUNT, 3))
    with torch.no_grad():
        e = enc(pts, cols, views, uv)
        base = den(x, torch.tensor([10]), e)
        feats = e.point_features.clone()
        near = torch.cdist(to_canonical(x[:, :1]), pts)[0, 0].argsort()[:8]
        feats[0, near] += 5.0
        e.point_features = feats
        moved = den(x, torch.tensor([10]), e)
    change = (moved - base).norm(dim=-1)[0]
    assert float(change[0]) > 3 * float(change[1:].median())


def _tiny_encoded(points: int = 128):
    torch.manual_seed(0)
    return Encoders()(torch.rand(2, points, 3), torch.rand(2, points, 3),
                      torch.randint(0, 255, (2, 4, 64, 64, 3), dtype=torch.uint8), torch.rand(2, 4, points, 2) * 2 - 1)


def test_self_conditioned_sampler_feeds_each_estimate_to_the_next_step():
    """Sampling a self-conditioned head: the first step sees no estimate, every later step the
    x_0 the step before produced, and that estimate changes the head's answer."""
    from drive_core.rigging.predictors import sample_joints

    den = Denoiser(DenoiserConfig("other", width=32, layers=1, self_condition=True)).eval()
    torch.nn.init.normal_(den.out.weight)
    e = _tiny_encoded()
    schedule = NoiseSchedule()
    seen, made = [], []

    class Recording:
        config = den.config
        memory = den.memory

        def __call__(self, x, t, enc, memory, x0_prev):
            seen.append(None if x0_prev is None else x0_prev.clone())
            v, logits = den(x, t, enc, memory, x0_prev)
            made.append(schedule.x0_from_v(x, t, v))
            return v, logits

    with torch.no_grad():
        x0, logits = sample_joints(schedule, Recording(), e, (2, 10, 4), steps=3,
                                   generator=torch.Generator().manual_seed(0))
        assert len(seen) == 3 and seen[0] is None
        assert all(torch.equal(seen[i], made[i - 1]) for i in (1, 2))
        assert torch.equal(x0, made[-1]) and logits.shape == (2, 10, 3)
        x_t, t = torch.randn(2, 10, 4), torch.tensor([500, 500])
        assert not torch.allclose(den(x_t, t, e)[0], den(x_t, t, e, x0_prev=made[0])[0])


def test_self_condition_estimate_is_the_heads_own_answer_for_half_the_rows():
    from drive_core.training.stages.joints import self_condition_estimate

    schedule = NoiseSchedule()
    plain = Denoiser(DenoiserConfig("body", width=32, layers=1))
    x_t, t = torch.randn(64, BODY_COUNT, 3), torch.randint(0, 1000, (64,))
    e = _tiny_encoded(64)
    e = type(e)(*(x.repeat_interleave(32, 0) for x in (e.points, e.point_features, e.point_global, e.view_maps, e.uv)))
    assert self_condition_estimate(schedule, plain, x_t, t, e, None) is None
    den = Denoiser(DenoiserConfig("body", width=32, layers=1, self_condition=True))
    torch.nn.init.normal_(den.out.weight)
    est = self_condition_estimate(schedule, den, x_t, t, e, torch.Generator().manual_seed(0))
    with torch.no_grad():
        own = schedule.x0_from_v(x_t, t, den(x_t, t, e))
    fed = est.abs().sum(dim=(1, 2)) > 0
    assert 16 < int(fed.sum()) < 48 and not est.requires_grad
    assert torch.allclose(est[fed], own[fed]) and bool((est[~fed] == 0).all())


def test_canonical_order_puts_body_first_and_marks_missing_joints():
    names = ("J_Sec_Hair1_01",) + tuple(n for n in BODY_JOINTS if n != "J_Bip_C_UpperChest")
    parents = np.full(len(names), -1)
    sk = Skeleton(names, parents, np.zeros((len(names), 3)), tuple("hair" if "Sec" in n else "body" for n in names))
    order, present = canonical_order(sk)
    assert len(order) == 26 and order[3] == -1 and not present[3] and present.sum() == 24
    assert names[order[0]] == "J_Bip_C_Hips" and names[order[-1]] == "J_Sec_Hair1_01"


def test_body_mirror_swaps_sides():
    for i, j in enumerate(BODY_MIRROR):
        a, b = BODY_JOINTS[i], BODY_JOINTS[j]
        assert a.replace("_L_", "_R_") == b or a.replace("_R_", "_L_") == b or (a == b and "_C_" in a)


def test_mirrored_rows_are_consistent(tiny_dataset):
    """A mirrored row's view coordinates are those of its mirrored points, its joints keep their
    relation to the points, and mirroring twice gives the row back."""
    ts = load_trainset(tiny_dataset, progress=False)
    batch = make_batch(ts.arrays, np.arange(3))
    m = mirror_batch(batch, torch.tensor([True, False, True]))
    np.testing.assert_allclose(m["uv"][0].numpy(), view_coordinates(m["points"][0].numpy()), atol=2e-3)
    assert torch.equal(m["points"][1], batch["points"][1])
    # the left hand of the mirrored character is the old right hand, mirrored
    left = BODY_JOINTS.index("J_Bip_L_Hand")
    right = BODY_JOINTS.index("J_Bip_R_Hand")
    assert torch.allclose(m["joints"][0, left], batch["joints"][0, right] * torch.tensor([-1.0, 1, 1]))
    assert m["joints"][0, left, 0] > 0  # the character's left is +X
    back = mirror_batch(m, torch.tensor([True, False, True]))
    for key in ("points", "views", "joints", "parents", "skin_index", "groups"):
        assert torch.equal(back[key], batch[key]), key
    assert torch.allclose(back["uv"], batch["uv"])
    # skin weights keep pointing at the same body part
    p = 0
    jm = m["skin_index"][0, p, 0]
    jb = batch["skin_index"][0, p, 0]
    assert int(jm) == (BODY_MIRROR[int(jb)] if int(jb) < 25 else int(jb))


def test_view_coordinates_land_on_the_character(tiny_dataset):
    """Projected points fall on lit pixels of the stored canonical views."""
    ts = load_trainset(tiny_dataset, progress=False)
    views, uv = ts.arrays["views"][0], ts.arrays["uv"][0].astype(np.float32)
    size = views.shape[1]
    for v in range(4):
        px = np.clip(((uv[v] + 1) / 2 * size).astype(int), 0, size - 1)
        lit = views[v][px[:, 1], px[:, 0]].max(axis=1) > 10
        assert lit.mean() > 0.95


def test_secondary_regression_baseline_fits_one_character(tiny_dataset):
    """The set regressor (targets paired with its own predictions) learns one character's
    secondary joints: its loss falls and the merged slots land on them."""
    from drive_core.rigging.predictors import encode_batch
    from drive_core.training.stages.joints import OtherRegressionStage, _joint_scores

    torch.manual_seed(0)
    ts = load_trainset(tiny_dataset, progress=False)
    row = next(r for r in ts.indices("train") if ts.arrays["joint_count"][r] > BODY_COUNT + 5)
    batch = make_batch(ts.arrays, np.array([row]))
    stage = OtherRegressionStage()
    model = stage.build({"width": 64, "layers": 1})
    steps = 300
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    # the decaying rate settles the matching: with a constant rate over 150 steps the final
    # slots jitter (CD 0.021-0.028 of the height here, 0.060 on CI); decayed over 300 steps,
    # 0.008-0.010 over 5 seeds
    decay = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    gen = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(steps):
        loss = stage.loss(model, batch, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        decay.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-10:]) < 0.2 * np.mean(losses[:10]), losses[::10]
    model.eval()
    with torch.no_grad():
        pos, grp = stage.predict(model, encode_batch(model.encoders, batch))[0]
    ref = batch["joints"][0, BODY_COUNT:int(batch["joint_count"][0])].numpy()
    cd, iou = _joint_scores(pos.numpy(), ref)
    assert len(pos) > 0 and cd < 0.03, (len(pos), len(ref), cd, iou)

"""The up/facing classifier: the cube rotation group, cloud normalisation, the training stage and
detect_orientation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from drive_core.axes import AXES
from drive_core.pointcloud import farthest_point_sample
from drive_core.rigging.orientation import (CUBE_ROTATIONS, OrientationNet, detect_orientation,
                                                normalise_cloud, rotation_axes)
from drive_core.training.stages.orientation import OrientationStage, random_tilts

torch.set_num_threads(1)

DATA = Path(__file__).resolve().parents[1] / "data" / "anime2400"


def _index(m: np.ndarray) -> int:
    hits = [k for k, r in enumerate(CUBE_ROTATIONS) if np.allclose(r, m)]
    assert len(hits) == 1
    return hits[0]


def test_cube_rotations_are_the_proper_rotation_group():
    assert CUBE_ROTATIONS.shape == (24, 3, 3) and CUBE_ROTATIONS.dtype == np.float64
    np.testing.assert_array_equal(CUBE_ROTATIONS[0], np.eye(3))
    for r in CUBE_ROTATIONS:
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
    assert len({r.round().astype(int).tobytes() for r in CUBE_ROTATIONS}) == 24
    for a in CUBE_ROTATIONS:
        for b in CUBE_ROTATIONS:
            _index(a @ b)


def test_rotation_axes_name_the_file_frame():
    assert rotation_axes(0) == ("+Y", "+Z")
    for k, r in enumerate(CUBE_ROTATIONS):
        up, facing = rotation_axes(k)
        np.testing.assert_array_equal(r @ [0, 1, 0], AXES[up])
        np.testing.assert_array_equal(r @ [0, 0, 1], AXES[facing])


def test_normalise_cloud_ignores_translation_and_scale_and_commutes_with_rotation():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) * [0.3, 1.0, 0.2]
    base = normalise_cloud(pts)
    assert isinstance(base, np.ndarray) and base.shape == pts.shape
    np.testing.assert_allclose(normalise_cloud(pts * 7.5 + [3.0, -2.0, 10.0]), base, atol=1e-9)
    np.testing.assert_allclose(np.sqrt((base ** 2).sum(1).mean()), 1.0)
    r = random_tilts(1, torch.Generator().manual_seed(1), np.pi)[0].double().numpy()
    np.testing.assert_allclose(normalise_cloud(pts @ r.T), base @ r.T, atol=1e-9)
    batch = torch.from_numpy(np.stack([pts, pts * 0.1 - 4.0]))
    out = normalise_cloud(batch)
    assert isinstance(out, torch.Tensor)
    np.testing.assert_allclose(out[1].numpy(), base, atol=1e-9)


@torch.no_grad()
def test_logits_permute_under_cube_rotations():
    torch.manual_seed(0)
    model = OrientationNet((16, 32), 32)
    pts = normalise_cloud(torch.randn(1, 64, 3))
    colors = torch.rand(1, 64, 3)
    base = model(pts, colors)[0]
    for j in (1, 9, 17):
        rj = CUBE_ROTATIONS[j]
        turned = model(pts @ torch.from_numpy(rj.T).float(), colors)[0]
        for m in range(24):
            assert turned[_index(rj @ CUBE_ROTATIONS[m])] == pytest.approx(float(base[m]), abs=1e-4)


def test_detect_orientation_returns_a_proper_cube_rotation():
    torch.manual_seed(0)
    model = OrientationNet((16, 32), 32)
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(600, 3)).astype(np.float32)
    rotation, confidence, probs = detect_orientation(model, pts, rng.random((600, 3)))
    assert rotation.shape == (3, 3) and probs.shape == (24,)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    k = int(np.argmax(probs))
    np.testing.assert_array_equal(rotation, CUBE_ROTATIONS[k].T)
    assert probs.sum() == pytest.approx(1.0) and confidence == pytest.approx(probs[k])


def test_stage_loss_decreases_on_real_rows():
    if not (DATA / "manifest.json").exists():
        pytest.skip(f"{DATA} is not available")
    from drive_core.training.batches import make_batch
    from drive_core.training.trainset import load_trainset

    ts = load_trainset(DATA, progress=False)
    batch = make_batch(ts.arrays, ts.indices("train")[:16])
    batch = {"points": batch["points"][:, :256], "colors": batch["colors"][:, :256]}
    stage = OrientationStage()
    torch.manual_seed(0)
    model = stage.build({"widths": (32, 64), "hidden": 64})
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(40):
        loss = stage.loss(model, batch, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-8:]) < 0.7 * np.mean(losses[:8])
    with torch.no_grad():
        metrics = stage.validate(model, {k: v[:2] for k, v in batch.items()})
    assert set(metrics) == {"accuracy", "left_right_swaps"}
    assert all(len(v) == 2 and all(0.0 <= x <= 1.0 for x in v) for v in metrics.values())


def test_random_colours_restyle_rows_within_range():
    from drive_core.training.stages.orientation import FLAT_SHARE, GREY_SHARE, random_colours

    colors = torch.rand(400, 50, 3)
    out = random_colours(colors, torch.Generator().manual_seed(0))
    assert out.shape == colors.shape and out.min() >= 0 and out.max() <= 1
    grey = (out.std(dim=2) < 1e-6).all(dim=1)  # equal channels: grey or flat rows
    flat = grey & (out.std(dim=(1, 2)) < 1e-6)
    assert abs(grey.float().mean() - GREY_SHARE - FLAT_SHARE) < 0.08
    assert abs(flat.float().mean() - FLAT_SHARE) < 0.05
    assert not torch.allclose(out[~grey], colors[~grey])  # the rest are restyled, not copied


def test_farthest_point_sample_batched_matches_one_cloud_at_a_time():
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0]], dtype=np.float32)
    np.testing.assert_array_equal(farthest_point_sample(line, 3), [0, 4, 2])  # start, far end, middle
    clouds = np.random.default_rng(1).normal(size=(3, 200, 3)).astype(np.float32)
    batched = farthest_point_sample(clouds, 20, start=5)
    for cloud, got in zip(clouds, batched):
        np.testing.assert_array_equal(got, farthest_point_sample(cloud, 20, start=5))


def test_detect_orientation_averages_the_draws():
    torch.manual_seed(0)
    model = OrientationNet((16, 32), 32)
    rng = np.random.default_rng(2)
    pts, colors = rng.normal(size=(2, 700, 3)).astype(np.float32), rng.random((2, 700, 3)).astype(np.float32)
    each = [detect_orientation(model, p, c)[2] for p, c in zip(pts, colors)]
    _, confidence, probs = detect_orientation(model, pts, colors)
    np.testing.assert_allclose(probs, (each[0] + each[1]) / 2, atol=1e-6)
    assert confidence == pytest.approx(probs.max())

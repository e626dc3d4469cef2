"""bench/denoise_error.py against a numpy twin: a fresh body head outputs v = 0 (its output layer
starts at zero), so its x_0 estimate at x_t is √ᾱ_t·x_t and each error can be computed by hand."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

pytestmark = pytest.mark.gl  # the tiny dataset renders views

BENCH = Path(__file__).resolve().parents[1] / "bench" / "denoise_error.py"


def _bench():
    spec = importlib.util.spec_from_file_location("denoise_error", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_denoise_errors_match_a_hand_computed_zero_v_head(tiny_dataset):
    from drive_core.training.batches import make_batch
    from drive_core.training.stages.joints import BODY_COUNT, BodyStage
    from drive_core.training.trainset import load_trainset

    ts = load_trainset(tiny_dataset, progress=False)
    stage = BodyStage()
    torch.manual_seed(0)
    model = stage.build({"width": 32, "layers": 1})
    stage.prepare(model, ts.arrays, ts.indices("train"))
    model.eval()
    rows = ts.indices("train")[:3]
    batch = make_batch(ts.arrays, rows)
    timesteps = [999, 500, 20]
    out = _bench().denoise_errors(stage, model, [batch], timesteps, steps=3, seed=0)

    ref = batch["joints"][:, :BODY_COUNT].numpy().astype(np.float64)
    present = batch["body_present"].numpy()
    x0 = model.head.frame.to_z(batch["joints"][:, :BODY_COUNT])
    gen = torch.Generator().manual_seed(0)
    for t in timesteps:
        noise = torch.randn(x0.shape, generator=gen)
        ab = float(stage.schedule.alpha_bar(torch.tensor(t)))
        estimate = np.sqrt(ab) * (np.sqrt(ab) * x0.numpy() + np.sqrt(1 - ab) * noise.numpy())
        canonical = model.head.frame.to_canonical(torch.from_numpy(estimate).float()).numpy()
        d = np.linalg.norm(canonical - ref, axis=-1)
        expected = np.mean([d[i][present[i]].mean() for i in range(len(rows))])
        assert out["x0_error_at_t"][str(t)] == pytest.approx(expected, rel=1e-4, abs=1e-6)
    errors = [out["x0_error_at_t"][str(t)] for t in timesteps]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.05  # less noise, closer to the truth
    assert len(out["sampling_step_error"]) == 3 and all(np.isfinite(out["sampling_step_error"]))

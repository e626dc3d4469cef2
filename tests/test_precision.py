"""The samplers' number format (drive_core.rigging.precision): the DRIVE_PRECISION switch, and a
rig whose samplers ran in bfloat16 against the same rig in float32."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drive_core.data.synthetic import T_POSE, generate_character
from drive_core.errors import DriveValueError
from drive_core.metrics import JOINT_TOLERANCE
from drive_core.rigging.precision import ENVIRONMENT, precision_mode, sampler_products, uses_bfloat16
from drive_core.rigging.rigger import Rigger
from drive_core.skeleton import BODY_JOINTS


def test_an_unknown_mode_is_named(monkeypatch):
    monkeypatch.setenv(ENVIRONMENT, "half")
    with pytest.raises(DriveValueError, match="DRIVE_PRECISION='half'"):
        precision_mode()


@pytest.mark.parametrize("mode, autocast", [("float32", False), ("bfloat16", True)])
def test_the_mode_sets_the_products_format(monkeypatch, mode, autocast):
    monkeypatch.setenv(ENVIRONMENT, mode)
    assert uses_bfloat16() is autocast
    a, b = torch.randn(8, 16), torch.randn(16, 4)
    with sampler_products():
        product = a @ b
    assert product.dtype == (torch.bfloat16 if autocast else torch.float32)
    assert not torch.is_autocast_enabled("cpu")  # only inside the context


def test_bfloat16_samplers_give_the_float32_body_joints(monkeypatch):
    """The same character and seed rigged with the samplers in each format: every body joint
    within a sixth of the evaluation tolerance of its float32 place (and not exactly there: the
    bfloat16 products ran), every weight row a
    distribution over the rig's joints."""
    g = generate_character(515151, n_splats=8000, config=T_POSE).gaussians
    height = float(np.ptp(g.means[:, 1]))
    rigger = Rigger.from_pretrained(threads=2)
    rigs = {}
    for mode in ("float32", "bfloat16"):
        monkeypatch.setenv(ENVIRONMENT, mode)
        rigs[mode] = rigger.rig(g, up="+Y", facing="+Z").rig
    body = {m: np.stack([r.skeleton.positions[r.skeleton.index(n)] for n in BODY_JOINTS]) for m, r in rigs.items()}
    error = np.linalg.norm(body["bfloat16"] - body["float32"], axis=1) / height
    assert 0.0 < error.max() < JOINT_TOLERANCE / 6, dict(zip(BODY_JOINTS, error.round(4)))  # > 0: it did run
    rig = rigs["bfloat16"]
    np.testing.assert_allclose(rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)
    assert rig.skin.joint_index.max() < len(rig.skeleton)

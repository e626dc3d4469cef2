"""WeightAverage: the exponential moving average `drive train --ema` validates and saves."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from drive_core.training.weight_average import WeightAverage


def _model() -> nn.Module:
    m = nn.Linear(1, 1)
    m.frozen = nn.Parameter(torch.tensor([0.1234567]), requires_grad=False)
    m.register_buffer("step_count", torch.tensor(7))  # an integer buffer is left alone
    return m


def test_average_follows_the_ramped_decay_by_hand():
    """shadow_n = d_n·shadow_(n-1) + (1 − d_n)·w_n with d_n = min(decay, (1+n)/(10+n))."""
    m = _model()
    with torch.no_grad():
        m.weight.fill_(0.0)
    avg = WeightAverage(m, decay=0.5)
    expected = 0.0
    for n, w in enumerate([1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0], start=1):
        with torch.no_grad():
            m.weight.fill_(w)
        avg.update(m)
        d = min(0.5, (1 + n) / (10 + n))
        expected = d * expected + (1 - d) * w
        assert avg.shadow["weight"].item() == pytest.approx(expected, rel=1e-6)
    assert "frozen" not in avg.shadow and "step_count" not in avg.shadow
    with avg.applied(m):  # frozen weights stay bit-equal
        assert m.frozen.item() == torch.tensor([0.1234567]).item()


def test_applied_swaps_the_average_in_and_the_raw_weights_back():
    m = _model()
    avg = WeightAverage(m, decay=0.9)
    with torch.no_grad():
        m.weight.fill_(3.0)
    avg.update(m)
    shadow = avg.shadow["weight"].clone()
    with avg.applied(m):
        assert torch.equal(m.weight, shadow)
    assert m.weight.item() == 3.0
    with pytest.raises(RuntimeError), avg.applied(m):  # restored even when the block fails
        raise RuntimeError("validation failed")
    assert m.weight.item() == 3.0


def test_state_round_trips_and_bad_decay_is_refused():
    m = _model()
    avg = WeightAverage(m, decay=0.99)
    avg.update(m)
    other = WeightAverage(_model(), decay=0.5)
    other.load_state_dict(avg.state_dict())
    assert other.decay == 0.99 and other.updates == 1
    assert all(torch.equal(other.shadow[k], avg.shadow[k]) for k in avg.shadow)
    for bad in (0.0, 1.0, -0.5):
        with pytest.raises(ValueError):
            WeightAverage(m, bad)

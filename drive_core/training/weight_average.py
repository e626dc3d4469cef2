"""An exponential moving average of a model's weights (Polyak averaging), for `drive train --ema`.

A diffusion head's weights wander from step to step at a useful learning rate; their average
over the last few hundred steps denoises better than any one of them. Validation and the run's
model.pt use the averaged weights; training continues on the raw ones.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn


class WeightAverage:
    """shadow ← d·shadow + (1 − d)·weights after every optimiser step, over the model's trainable
    parameters only (frozen encoders and buffers are never averaged, so they stay bit-equal and
    cost nothing per step). The decay ramps as min(decay, (1 + n) / (10 + n)) over the n updates
    so far, so the first steps do not keep the initial weights for a whole horizon."""

    def __init__(self, model: nn.Module, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"weight average decay must lie in (0, 1), not {decay}")
        self.decay, self.updates = decay, 0
        self.shadow = {k: p.detach().clone() for k, p in _trained(model)}

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for k, p in _trained(model):
            self.shadow[k].lerp_(p.detach(), 1.0 - d)

    @contextmanager
    def applied(self, model: nn.Module):
        """Within the block the model holds the averaged weights; the raw ones come back after."""
        raw = {k: p.detach().clone() for k, p in _trained(model)}
        model.load_state_dict(self.shadow, strict=False)
        try:
            yield model
        finally:
            model.load_state_dict(raw, strict=False)

    def state_dict(self) -> dict:
        return {"decay": self.decay, "updates": self.updates, "shadow": self.shadow}

    def load_state_dict(self, state: dict) -> None:
        self.decay, self.updates = float(state["decay"]), int(state["updates"])
        self.shadow = {k: v.clone() for k, v in state["shadow"].items()}


def _trained(model: nn.Module):
    """(name, parameter) of the parameters the optimiser updates."""
    return ((k, p) for k, p in model.named_parameters() if p.requires_grad)

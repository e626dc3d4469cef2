"""The `orientation` training stage: OrientationNet on canonical characters turned by random cube
rotations (see drive_core.rigging.orientation and the stage protocol in drive_core.training.loop)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from drive_core.rigging.orientation import ORIENTATION_POINTS, OrientationNet, normalise_cloud
from drive_core.rigging.predictors import OrientationPredictor

#: The largest extra tilt (radians) about a random axis added to each training rotation.
MAX_TILT = math.radians(15.0)
#: Std of the log of each axis's stretch before turning (proportions unlike the body model's).
STRETCH_LOG_STD = 0.15
#: Shares of training rows shown in grey (a mesh without texture) and in one flat colour.
GREY_SHARE, FLAT_SHARE = 0.25, 0.1


def random_colours(colors: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """colors (B, P, 3) in [0, 1] restyled per row: GREY_SHARE of the rows as luminance, FLAT_SHARE
    as one flat grey (shape alone must do), the rest with permuted channels and random gains, so
    the classifier leans on the shape rather than on the synthetic palette."""
    b = len(colors)
    pick = torch.rand(b, generator=generator)
    perm = torch.stack([torch.randperm(3, generator=generator) for _ in range(b)])
    gains = 0.6 + 0.8 * torch.rand(b, 1, 3, generator=generator)
    styled = (torch.gather(colors, 2, perm[:, None, :].expand_as(colors)) * gains).clamp(0, 1)
    grey = (colors @ torch.tensor([0.299, 0.587, 0.114]))[..., None].expand_as(colors)
    flat = (0.3 + 0.6 * torch.rand(b, 1, 1, generator=generator)).expand_as(colors)
    out = torch.where((pick < GREY_SHARE)[:, None, None], grey, styled)
    return torch.where(((pick >= GREY_SHARE) & (pick < GREY_SHARE + FLAT_SHARE))[:, None, None], flat, out)


def random_tilts(count: int, generator: torch.Generator, max_angle: float = MAX_TILT) -> torch.Tensor:
    """(count, 3, 3) rotations by a uniform angle in [-max_angle, max_angle] about a random axis."""
    axis = F.normalize(torch.randn(count, 3, generator=generator), dim=-1)
    angle = (torch.rand(count, generator=generator) * 2 - 1) * max_angle
    k = torch.zeros(count, 3, 3)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - k.transpose(1, 2)
    s, c = angle.sin()[:, None, None], angle.cos()[:, None, None]
    return torch.eye(3) + s * k + (1 - c) * (k @ k)


class OrientationStage(OrientationPredictor):
    """Train: each row stretched along its axes, turned by a random one of the 24 rotations
    composed with a small tilt, then scaled and moved at random, its colours restyled
    (`random_colours`); cross-entropy over the 24 classes. Validate: every row under all
    24 rotations (deterministic)."""

    metric = "accuracy"

    def loss(self, model: OrientationNet, batch: dict, generator: torch.Generator) -> torch.Tensor:
        points = batch["points"][:, :ORIENTATION_POINTS]
        b = len(points)
        target = torch.randint(len(model.rotations), (b,), generator=generator)
        turn = model.rotations[target] @ random_tilts(b, generator)
        scale = torch.exp(torch.randn(b, 1, 1, generator=generator))
        stretch = torch.exp(STRETCH_LOG_STD * torch.randn(b, 1, 3, generator=generator))
        shift = torch.randn(b, 1, 3, generator=generator)
        file = scale * (points * stretch) @ turn.transpose(1, 2) + shift
        logits = model(normalise_cloud(file), random_colours(batch["colors"][:, :ORIENTATION_POINTS], generator))
        return F.cross_entropy(logits, target)

    def validate(self, model: OrientationNet, batch: dict) -> dict[str, list[float]]:
        """Per row: "accuracy" over its 24 rotations, and "left_right_swaps", the fraction of them
        whose predicted correction sends the character's left (+X) to -X (facing off by 180°
        about up, or upside down with the facing right)."""
        rots = model.rotations
        n = len(rots)
        points = batch["points"][:, :ORIENTATION_POINTS]
        colors = batch["colors"][:, :ORIENTATION_POINTS]
        b, p = points.shape[:2]
        files = torch.einsum("kij,bpj->bkpi", rots, points).reshape(b * n, p, 3)
        pred = model(normalise_cloud(files), colors.repeat_interleave(n, 0)).argmax(-1).reshape(b, n)
        truth = torch.arange(n).expand(b, n)
        # residual[b, k] = rots[pred].T @ rots[k], the canonical character after the correction
        residual = rots[pred].transpose(-1, -2) @ rots[truth]
        return {"accuracy": (pred == truth).float().mean(1).tolist(),
                "left_right_swaps": (residual[..., 0, 0] < -0.5).float().mean(1).tolist()}

"""Detect a file's up and facing axes: a classifier over the 24 proper axis-aligned rotations.

Class k means "the file = CUBE_ROTATIONS[k] @ canonical" (canonical: +Y up, facing +Z, left hand
at +X), so CUBE_ROTATIONS[k].T brings the file back to the canonical axes.

The network scores how canonical the cloud looks after each of the 24 candidate corrections, with
one shared scorer: logit_k = score(CUBE_ROTATIONS[k].T @ points). The classifier is therefore
exactly equivariant (rotating the input by a cube rotation permutes its logits), every training
cloud is compared against its 23 wrong orientations, and the scorer only has to learn what an
upright, front-facing character looks like (skin-coloured faces in front, hair behind, feet
pointing forward).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drive_core.axes import AXES
from drive_core.pointcloud import farthest_point_sample

#: Points the network reads (a farthest-point sample; the packed rows' first 512 points are one).
ORIENTATION_POINTS = 512

_UP_ORDER = ("+Y", "-Y", "+X", "-X", "+Z", "-Z")
_FACING_ORDER = ("+Z", "-Z", "+X", "-X", "+Y", "-Y")


def _cube_rotations() -> tuple[np.ndarray, tuple[tuple[str, str], ...]]:
    """(24, 3, 3) rotations and their (up, facing) names, ordered by up then facing."""
    mats, names = [], []
    for up in _UP_ORDER:
        for facing in _FACING_ORDER:
            u, f = np.array(AXES[up], dtype=np.float64), np.array(AXES[facing], dtype=np.float64)
            if abs(u @ f) > 0:
                continue
            mats.append(np.stack([np.cross(u, f), u, f], axis=1))  # columns: images of +X, +Y, +Z
            names.append((up, facing))
    return np.stack(mats), tuple(names)


#: (24, 3, 3) float64 proper rotations taking canonical axes to a file's axes; index 0 is identity.
CUBE_ROTATIONS, _AXIS_NAMES = _cube_rotations()
#: (24,) int64: each class's up axis, an index into ("+Y", "-Y", "+X", "-X", "+Z", "-Z").
UP_OF_CLASS = np.array([_UP_ORDER.index(up) for up, _ in _AXIS_NAMES], dtype=np.int64)


def rotation_axes(index: int) -> tuple[str, str]:
    """The (up, facing) axes, in the file's frame ("+Z", "-Y", ...), of CUBE_ROTATIONS[index]."""
    return _AXIS_NAMES[index]


def normalise_cloud(points):
    """points (..., N, 3) numpy array or tensor -> the same type and shape, centred at the mean and
    divided by the RMS distance to it. Invariant to translation and scale and commutes with any
    rotation, so it never needs to know which axis is up."""
    t = torch.as_tensor(points)
    centred = t - t.mean(dim=-2, keepdim=True)
    radius = centred.square().sum(dim=-1).mean(dim=-1).sqrt().clamp_min(1e-8)
    out = centred / radius[..., None, None]
    return out.numpy() if isinstance(points, np.ndarray) else out


class OrientationNet(nn.Module):
    """forward(points (B, P, 3) normalised, colors (B, P, 3) in [0, 1]) -> logits (B, 24) over
    CUBE_ROTATIONS.

    A PointNet scorer: a per-point MLP over (corrected position, colour), max- and mean-pooled,
    then an MLP to one score per candidate correction."""

    def __init__(self, widths: tuple[int, ...] = (64, 128), hidden: int = 128):
        super().__init__()
        self.register_buffer("rotations", torch.from_numpy(CUBE_ROTATIONS).float(), persistent=False)
        self.position = nn.Linear(3, widths[0])
        self.colour = nn.Linear(3, widths[0], bias=False)
        layers = [m for a, b in zip(widths[:-1], widths[1:]) for m in (nn.GELU(), nn.Linear(a, b))]
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(2 * widths[-1], hidden), nn.GELU(), nn.Linear(hidden, 1))

    def forward(self, points: torch.Tensor, colors: torch.Tensor) -> torch.Tensor:
        # candidates[b, k, p] = rotations[k].T @ points[b, p]
        candidates = torch.einsum("kji,bpj->bkpi", self.rotations, points)
        x = self.position(candidates) + self.colour(colors - 0.5)[:, None]
        x = F.gelu(self.point_mlp(x))
        pooled = torch.cat([x.amax(dim=2), x.mean(dim=2)], dim=-1)
        return self.head(pooled).squeeze(-1)


@torch.no_grad()
def detect_orientation(model: OrientationNet, points: np.ndarray,
                       colors: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """points (D, N, 3) in the file's coordinates and colors (D, N, 3) float in [0, 1]: D samples
    (draws) of one cloud, or one sample as (N, 3) -> (rotation (3, 3) float64 taking the file's
    axes to +Y up / +Z facing, confidence (the winning class's probability), probabilities (24,)
    float64 over CUBE_ROTATIONS, the mean of the draws').

    Draws of more than ORIENTATION_POINTS points are farthest-point subsampled first (all in one
    loop) and scored in one batch."""
    points = np.asarray(points, dtype=np.float32)
    colors = np.asarray(colors, dtype=np.float32)
    if points.ndim == 2:
        points, colors = points[None], colors[None]
    if points.shape[1] > ORIENTATION_POINTS:
        keep = farthest_point_sample(points, ORIENTATION_POINTS)
        points, colors = np.take_along_axis(points, keep[..., None], 1), np.take_along_axis(colors, keep[..., None], 1)
    logits = model(normalise_cloud(torch.from_numpy(points)), torch.from_numpy(colors))
    probs = torch.softmax(logits.double(), dim=-1).mean(dim=0).numpy()
    k = int(np.argmax(probs))
    return CUBE_ROTATIONS[k].T.copy(), float(probs[k]), probs

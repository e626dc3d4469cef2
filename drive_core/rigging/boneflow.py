"""BoneFlow (paper §3.2, after TARig): at every point, the vector from the point's nearest joint
to that joint's parent. A per-point network predicts it from the point and view features; the
bone connection (drive_core.rigging.bones) uses the prediction to pick each joint's parent.

Shapes: B characters, P points, J joints, C encoder channels, V = 4 views. Flow is in canonical
units (the character is 1 tall).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from drive_core.rigging.features import Encoded, sample_view_features
from drive_core.rigging.gsdiff import fourier, to_normalised

#: Smooth-L1 switches from quadratic to linear at this error (canonical units): bones are
#: 0.02–0.25 long, so a larger beta would make the loss almost purely quadratic and its
#: gradients vanish near the answer.
LOSS_BETA = 0.01
FOURIER_BANDS = 6


def flow_targets(points: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor,
                 counts: torch.Tensor) -> torch.Tensor:
    """Ground-truth BoneFlow.

    points (B, P, 3), joints (B, J, 3), parents (B, J) long (-1 for the root and padding),
    counts (B,) long: only a row's first counts[b] joints are real. Returns (B, P, 3): for each
    point, joints[parent[n]] − joints[n] where n is its nearest real joint; zero where n is a root.
    """
    d = torch.cdist(points, joints)
    real = torch.arange(joints.shape[1], device=joints.device)[None, :] < counts[:, None]
    nearest = d.masked_fill(~real[:, None, :], float("inf")).argmin(dim=-1)
    parent = torch.gather(parents, 1, nearest)
    rows = torch.arange(len(points), device=points.device)[:, None]
    vec = joints[rows, parent.clamp_min(0)] - joints[rows, nearest]
    return vec * (parent >= 0).unsqueeze(-1).to(vec.dtype)


class BoneFlowNet(nn.Module):
    """A per-point MLP over [point features (C), Fourier features of the normalised position
    (36), bilinear view features (V·C)] -> flow (B, P, 3) in canonical units.

    forward(enc: Encoded) -> (B, P, 3)."""

    def __init__(self, channels: int = 96, hidden: int = 128, views: int = 4):
        super().__init__()
        c_in = channels + 3 * 2 * FOURIER_BANDS + views * channels
        self.net = nn.Sequential(nn.LayerNorm(c_in), nn.Linear(c_in, hidden), nn.GELU(),
                                 nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 3))
        nn.init.zeros_(self.net[-1].weight)  # start from zero flow: no early loss spike
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, enc: Encoded) -> torch.Tensor:
        x = torch.cat([enc.point_features, fourier(to_normalised(enc.points), FOURIER_BANDS),
                       sample_view_features(enc.view_maps, enc.uv)], dim=-1)
        return self.net(x)


def boneflow_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """pred, target (B, P, 3) -> scalar smooth-L1 (beta LOSS_BETA) mean over points and axes."""
    return F.smooth_l1_loss(pred, target, beta=LOSS_BETA)

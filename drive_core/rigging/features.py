"""The encoders: a DGCNN over the sampled means, a small CNN over the four canonical views, and
the lookups the heads use (paper eq. 2's kNN gather, per-point view features).

Shapes: B characters, P points, V = 4 views, C channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


#: Above this many query-reference pairs, gradient-free 3D lookups use a k-d tree instead of a
#: dense distance matrix (skinning 100k Gaussians against the 1024 sampled means).
KD_TREE_PAIRS = 1 << 22


def knn(query: torch.Tensor, ref: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """query (B, Q, D), ref (B, P, D) -> (distances (B, Q, k), indices (B, Q, k)) of the k nearest refs."""
    k = min(k, ref.shape[1])
    if query.shape[-1] == 3 and query.shape[1] * ref.shape[1] > KD_TREE_PAIRS and not (
            torch.is_grad_enabled() and (query.requires_grad or ref.requires_grad)):
        from scipy.spatial import cKDTree

        workers = torch.get_num_threads()  # the same answer on any number of threads
        out = [cKDTree(r.double().numpy()).query(q.double().numpy(), k=k, workers=workers) for q, r in zip(query, ref)]
        dist = torch.tensor(np.stack([d.reshape(len(d), k) for d, _ in out]), dtype=query.dtype)
        idx = torch.tensor(np.stack([i.reshape(len(i), k) for _, i in out]), dtype=torch.long)
        return dist, idx
    d2 = torch.cdist(query, ref).clamp_min(0)
    return torch.topk(d2, k=k, dim=-1, largest=False)


def gather_rows(features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """features (B, P, C), index (B, Q, k) -> (B, Q, k, C)."""
    b, q, k = index.shape
    flat = index.reshape(b, q * k, 1).expand(-1, -1, features.shape[-1])
    return torch.gather(features, 1, flat).reshape(b, q, k, features.shape[-1])


def inverse_distance_weights(query: torch.Tensor, points: torch.Tensor, k: int = 8,
                             eps: float = 1e-3) -> tuple[torch.Tensor, torch.Tensor]:
    """Paper eq. 2's weights: query (B, Q, 3), points (B, P, 3) -> (indices (B, Q, k) of each
    query's k nearest points, weights (B, Q, k) proportional to 1 / (distance + eps), rows summing to 1)."""
    dist, idx = knn(query, points, k)
    w = 1.0 / (dist + eps)
    return idx, w / w.sum(dim=-1, keepdim=True)


def inverse_distance_features(query: torch.Tensor, points: torch.Tensor, features: torch.Tensor,
                              k: int = 8, eps: float = 1e-3) -> torch.Tensor:
    """Paper eq. 2: each query (B, Q, 3) averages the features (B, P, C) of its k nearest points
    (B, P, 3), weighted by inverse distance -> (B, Q, C)."""
    idx, w = inverse_distance_weights(query, points, k, eps)
    return (gather_rows(features, idx) * w.unsqueeze(-1)).sum(dim=2)


def mlp_in_place(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """`layers(x)` for a stack of Linear and GELU layers; without grad the GELUs run in place (no
    new array per activation: on a CPU a third of SkinNet's scoring time at 8192 points), so x
    itself is overwritten when the first layer is a GELU."""
    if torch.is_grad_enabled():
        return layers(x)
    for layer in layers:
        x = torch.ops.aten.gelu_(x, approximate=layer.approximate) if isinstance(layer, nn.GELU) else layer(x)
    return x


class EdgeConv(nn.Module):
    """DGCNN edge convolution with a one-layer edge MLP: h_i = act(norm(max_j W·[x_i, x_j − x_i])).

    W·[x_i, x_j − x_i] = (W_a − W_b)·x_i + W_b·x_j, so the max over neighbours is taken of the
    per-point products W_b·x_j before the (monotone) activation: no (B, P, k, C) tensor of edge
    features is built, which is what keeps the encoder cheap on a CPU."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.center = nn.Linear(c_in, c_out)
        self.neighbour = nn.Linear(c_in, c_out, bias=False)
        self.norm = nn.LayerNorm(c_out)

    def forward(self, x: torch.Tensor, neighbours: torch.Tensor) -> torch.Tensor:
        """x (B, P, C_in), neighbours (B, P, k) -> (B, P, C_out)."""
        b = self.neighbour(x)
        a = self.center(x) - b
        return F.leaky_relu(self.norm(a + gather_rows(b, neighbours).amax(dim=2)), 0.2)


class PointEncoder(nn.Module):
    """DGCNN over the sampled means. The first convolutions use the k-nearest graph in space; the
    last rebuilds the graph in feature space (DGCNN's 'dynamic' graph), which links points that
    look alike however far apart they are (both hands, both sleeves). Rebuilding it only once,
    not per layer, halves the encoder's time on a CPU. Input per point: position and colour.

    forward(points (B, P, 3), colors (B, P, 3)) -> (per-point features (B, P, C), global (B, C))."""

    def __init__(self, channels: int = 96, k: int = 12, widths: tuple[int, ...] = (48, 48, 64)):
        super().__init__()
        self.k = k
        dims = (6,) + widths
        self.convs = nn.ModuleList(EdgeConv(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.fuse = nn.Sequential(nn.Linear(sum(widths), channels), nn.LayerNorm(channels), nn.GELU())
        self.glob = nn.Sequential(nn.Linear(2 * channels, channels), nn.GELU())
        self.channels = channels

    def forward(self, points: torch.Tensor, colors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([points, colors - 0.5], dim=-1)
        with torch.no_grad():
            _, spatial = knn(points, points, self.k)
        outs = []
        for i, conv in enumerate(self.convs):
            if i == len(self.convs) - 1:
                with torch.no_grad():
                    _, graph = knn(x, x, self.k)
            else:
                graph = spatial
            x = conv(x, graph)
            outs.append(x)
        feats = self.fuse(torch.cat(outs, dim=-1))
        glob = self.glob(torch.cat([feats.amax(dim=1), feats.mean(dim=1)], dim=-1))
        return feats, glob


class ImageEncoder(nn.Module):
    """A small CNN shared by the four views: (B, V, S, S, 3) uint8 -> feature maps (B, V, C, S/8, S/8)."""

    def __init__(self, channels: int = 96):
        super().__init__()

        def block(a, b, stride):
            return nn.Sequential(nn.Conv2d(a, b, 3, stride, 1), nn.GroupNorm(8, b), nn.GELU())

        self.net = nn.Sequential(block(3, 32, 2), block(32, 48, 2), block(48, 64, 2), block(64, channels, 1))
        self.channels = channels

    def forward(self, views: torch.Tensor) -> torch.Tensor:
        b, v, s, _, c = views.shape
        x = views.reshape(b * v, s, s, c).permute(0, 3, 1, 2).float() / 255.0 - 0.5
        out = self.net(x)
        return out.reshape(b, v, *out.shape[1:])


def view_tokens(maps: torch.Tensor, view_embedding: torch.Tensor) -> torch.Tensor:
    """maps (B, V, C, h, w), view_embedding (V, C) -> tokens (B, V·h·w, C)."""
    b, v, c, h, w = maps.shape
    tokens = maps.permute(0, 1, 3, 4, 2) + view_embedding[None, :, None, None, :]
    return tokens.reshape(b, v * h * w, c)


def sample_view_features(maps: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """maps (B, V, C, h, w), uv (B, V, P, 2) in [-1, 1] -> per-point features (B, P, V·C), bilinear."""
    b, v, c, h, w = maps.shape
    grid = uv.reshape(b * v, -1, 1, 2).float()
    s = F.grid_sample(maps.reshape(b * v, c, h, w), grid, align_corners=False, padding_mode="border")
    return s.reshape(b, v, c, -1).permute(0, 3, 1, 2).reshape(b, -1, v * c)


@dataclass
class Encoded:
    """What the encoders produce for a batch: points (B, P, 3), point_features (B, P, C),
    point_global (B, C), view_maps (B, V, C, h, w), uv (B, V, P, 2)."""

    points: torch.Tensor
    point_features: torch.Tensor
    point_global: torch.Tensor
    view_maps: torch.Tensor
    uv: torch.Tensor

    def detached(self) -> "Encoded":
        return Encoded(*(t.detach() for t in (self.points, self.point_features, self.point_global, self.view_maps,
                                                self.uv)))


class Encoders(nn.Module):
    """The point and image encoders together: forward(batch dict) -> Encoded."""

    def __init__(self, channels: int = 96, k: int = 12):
        super().__init__()
        self.points = PointEncoder(channels, k)
        self.images = ImageEncoder(channels)
        self.channels = channels

    def forward(self, points, colors, views, uv) -> Encoded:
        feats, glob = self.points(points, colors)
        return Encoded(points, feats, glob, self.images(views), uv)


class FrozenEncoderModel(nn.Module):
    """Frozen encoders (never trained, always in eval mode, even under train()) + a trainable
    head: the model of a stage that reuses another run's encoders (boneflow, skin)."""

    def __init__(self, encoders: Encoders, head: nn.Module):
        super().__init__()
        self.encoders = encoders.requires_grad_(False).eval()
        self.head = head

    def train(self, mode: bool = True) -> "FrozenEncoderModel":
        super().train(mode)
        self.encoders.eval()
        return self

"""The rigger's inputs for one character, in the canonical frame: sampled points with colours,
the four canonical views, and where each point lands in each view.

Training and inference build these the same way (`RigInputs.from_gaussians` at run time,
`drive_core.training.trainset` from dataset samples), so a model sees the same thing in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.pointcloud import farthest_point_sample
from drive_core.sh import SH_C0
from drive_core.render.views import canonical_cameras

#: Points the encoders read (a farthest-point sample; any prefix of one is itself one).
POINTS = 1024
#: Side of the views the image encoder reads (dataset views are downsampled to this).
VIEW_SIZE = 64
#: Gaussians below this opacity are dropped before sampling.
MIN_OPACITY = 0.1
VIEW_ORDER = ("front", "back", "left", "right")


def downsample_views(views: np.ndarray, size: int = VIEW_SIZE) -> np.ndarray:
    """views: (V, H, W, 3) uint8 with H, W multiples of size -> (V, size, size, 3) uint8 box-filtered."""
    v, h, w, c = views.shape
    fy, fx = h // size, w // size
    out = views.reshape(v, size, fy, size, fx, c).astype(np.float32).mean(axis=(2, 4))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def view_coordinates(points: np.ndarray) -> np.ndarray:
    """points: (P, 3) canonical -> (V, P, 2) float32 in [-1, 1] (grid_sample order: x right, y down),
    the projection of each point into each canonical view."""

    cams = canonical_cameras(VIEW_SIZE, VIEW_SIZE)
    out = np.empty((len(VIEW_ORDER), len(points), 2), dtype=np.float32)
    for v, name in enumerate(VIEW_ORDER):
        pixels, _ = cams[name].project(points)
        out[v] = (pixels / VIEW_SIZE * 2.0 - 1.0).astype(np.float32)
    return np.nan_to_num(np.clip(out, -2.0, 2.0), nan=-2.0)


def opaque_sample(g: Gaussians, count: int = POINTS, min_opacity: float = MIN_OPACITY) -> np.ndarray:
    """Indices (≤count,) of a farthest-point sample of g's opaque means (all means if none are)."""
    opaque = np.flatnonzero(g.opacities >= min_opacity)
    if len(opaque) == 0:
        opaque = np.arange(len(g))
    return opaque[farthest_point_sample(g.means[opaque], count)]


@dataclass(frozen=True)
class RigInputs:
    """points: (P, 3) float32 canonical means. colors: (P, 3) float32 in [0, 1].
    views: (V, S, S, 3) uint8. uv: (V, P, 2) float32 view coordinates of the points."""

    points: np.ndarray
    colors: np.ndarray
    views: np.ndarray
    uv: np.ndarray

    def tensors(self) -> tuple:
        """(points, colors, views, uv) as a batch of one, the encoders' arguments."""
        import torch

        return tuple(torch.from_numpy(np.ascontiguousarray(a))[None]
                     for a in (self.points, self.colors, self.views, self.uv))

    @staticmethod
    def from_gaussians(g: Gaussians, views: np.ndarray, index: np.ndarray | None = None) -> "RigInputs":
        """g in the canonical frame; views (V, H, W, 3) uint8 rendered by the canonical cameras;
        index: the sampled Gaussians (default: opaque_sample(g))."""
        index = opaque_sample(g) if index is None else np.asarray(index)[:POINTS]
        points = g.means[index].astype(np.float32)
        colors = np.clip(0.5 + SH_C0 * g.sh[index, 0, :], 0.0, 1.0).astype(np.float32)
        small = views if views.shape[1] == VIEW_SIZE else downsample_views(views)
        return RigInputs(points, colors, small, view_coordinates(points))

"""Display variants of the shown splats, with no GL: a joint's skinning weights as a heat map and
the splat centres as points. The viewport uploads the variant in place of the splats
(`Viewport.show_variant`): same count and order, so the skin and the pose still apply.

Heat map: each splat's colour becomes HEAT_COLORS interpolated at its weight for the joint (the
sum of its top-4 slots naming that joint; view-dependent SH is dropped so the colour is exact).
Points: each splat shrinks to a dot of POINT_SCALE of the scene's size, fully opaque, so the
renderer's low-pass filter draws it about a pixel wide.
"""

from __future__ import annotations

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.sh import rgb_to_sh_dc

#: weight 0 -> 1: dark blue, cyan, yellow, red (a short "jet"-like ramp, readable on grey)
HEAT_STOPS = np.array([0.0, 0.35, 0.7, 1.0])
HEAT_COLORS = np.array([[0.10, 0.12, 0.35], [0.10, 0.75, 0.90], [1.00, 0.90, 0.15], [0.95, 0.15, 0.10]])
POINT_SCALE = 1e-4  # of the bounding-box diagonal
POINT_OPACITY = 0.99


def joint_weights(joint_index: np.ndarray, joint_weight: np.ndarray, joint: int) -> np.ndarray:
    """(N,) the weight of `joint` for every point of a top-4 skin (N, 4) + (N, 4)."""
    return np.where(np.asarray(joint_index) == joint, np.asarray(joint_weight, dtype=np.float32), 0.0).sum(axis=1)


def heat_colors(weights: np.ndarray) -> np.ndarray:
    """(N, 3) float32 colours for weights (N,) in 0..1."""
    w = np.clip(np.asarray(weights, dtype=np.float64), 0.0, 1.0)
    return np.stack([np.interp(w, HEAT_STOPS, HEAT_COLORS[:, c]) for c in range(3)], axis=1).astype(np.float32)


def display_variant(g: Gaussians, colors: np.ndarray | None = None, points: bool = False) -> Gaussians:
    """`g` recoloured with `colors` (N, 3) (None: its own colours) and, with `points`, shrunk to dots."""
    changes = {}
    if colors is not None:
        sh = np.zeros_like(g.sh)
        sh[:, 0] = rgb_to_sh_dc(np.asarray(colors, dtype=np.float32))
        changes["sh"] = sh
    if points:
        lo, hi = g.bounds()
        size = POINT_SCALE * max(float(np.linalg.norm(hi - lo)), 1e-6)
        changes["log_scales"] = np.full_like(g.log_scales, np.log(size))
        logit = float(np.log(POINT_OPACITY / (1.0 - POINT_OPACITY)))
        changes["opacity_logits"] = np.full_like(g.opacity_logits, logit)
    return g.replace(**changes) if changes else g

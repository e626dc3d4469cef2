"""Numpy twins of the GPU stages (prepare.comp and splat_draw.glsl), for tests and benchmarks.

They follow the shaders line for line in float64; GPU read-backs are compared against them.
"""

from __future__ import annotations

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.pose import blend_matrices
from drive_core.render.camera import Camera
from drive_core.sh import sh_to_rgb


def prepare(g: Gaussians, camera: Camera, bones: np.ndarray | None = None,
            joint_index: np.ndarray | None = None, joint_weight: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-splat projection, like prepare.comp. Returns center (N, 2) px, depth (N,),
    radius (N,) 3σ px, conic (N, 3) (a, b, c) of [[a, b], [b, c]], opacity (N,), color (N, 3),
    cov2d (N, 2, 2) (with the +0.3 px² low-pass), visible (N,) bool."""
    mean = g.means.astype(np.float64)
    cov = g.covariances()
    opacity = g.opacities.astype(np.float64)
    a3 = None
    if bones is not None:
        a = blend_matrices(bones, joint_index, joint_weight)
        a3 = a[:, :3, :3]
        mean = np.einsum("nij,nj->ni", a3, mean) + a[:, :3, 3]
        cov = a3 @ cov @ a3.transpose(0, 2, 1)
    view = camera.view
    t = mean @ view[:3, :3].T + view[:3, 3]
    depth = -t[:, 2]
    fx, fy = camera.focal
    cx, cy = camera.principal
    tan_x, tan_y = camera.tan_half_fov
    safe = np.where(np.abs(depth) > 1e-12, depth, 1e-12)
    tx = np.clip(t[:, 0] / safe, -1.3 * tan_x, 1.3 * tan_x) * safe
    ty = np.clip(t[:, 1] / safe, -1.3 * tan_y, 1.3 * tan_y) * safe
    n = len(g)
    j = np.zeros((n, 2, 3))
    j[:, 0, 0] = fx / safe
    j[:, 0, 2] = fx * tx / safe**2
    j[:, 1, 1] = -fy / safe
    j[:, 1, 2] = -fy * ty / safe**2
    tm = j @ view[:3, :3]
    cov2 = tm @ cov @ tm.transpose(0, 2, 1) + 0.3 * np.eye(2)
    ca, cb, cc = cov2[:, 0, 0], cov2[:, 0, 1], cov2[:, 1, 1]
    det = ca * cc - cb * cb
    mid = 0.5 * (ca + cc)
    lam = mid + np.sqrt(np.maximum(mid * mid - det, 0.0))
    radius = 3.0 * np.sqrt(lam)
    center = np.stack([cx + fx * t[:, 0] / safe, cy - fy * t[:, 1] / safe], axis=1)
    visible = (
        (depth >= camera.near) & (opacity >= 1 / 255) & (det > 0)
        & (center[:, 0] + radius >= 0) & (center[:, 0] - radius <= camera.width)
        & (center[:, 1] + radius >= 0) & (center[:, 1] - radius <= camera.height)
    )
    dirs = mean - camera.position
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    if a3 is not None:
        dirs = np.einsum("nji,nj->ni", a3, dirs)  # A3^T dir: view direction in the rest frame
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        conic = np.stack([cc / det, -cb / det, ca / det], axis=1)
    return {
        "center": center, "depth": depth, "radius": radius, "conic": conic, "opacity": opacity,
        "color": sh_to_rgb(g.sh.astype(np.float64), dirs), "cov2d": cov2, "visible": visible,
    }


def rasterize(prepared: dict[str, np.ndarray], width: int, height: int, background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Blend prepared splats back to front into (H, W, 3) float64, like splat_draw.glsl
    (α = min(0.99, o·exp(-½ dᵀ C d)), α < 1/255 skipped, pixel centres at +0.5). For small sets."""
    ys, xs = np.mgrid[0:height, 0:width] + 0.5
    out = np.broadcast_to(np.asarray(background, dtype=np.float64), (height, width, 3)).copy()
    idx = np.flatnonzero(prepared["visible"])
    for i in idx[np.argsort(-prepared["depth"][idx], kind="stable")]:
        dx, dy = xs - prepared["center"][i, 0], ys - prepared["center"][i, 1]
        a, b, c = prepared["conic"][i]
        power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
        alpha = np.minimum(0.99, prepared["opacity"][i] * np.exp(power))
        alpha = np.where(alpha < 1 / 255, 0.0, alpha)[..., None]
        out = prepared["color"][i] * alpha + out * (1 - alpha)
    return out

"""Which joint the mouse is over: joints projected through the viewport's camera, pure numpy.

Pixels follow drive_core.render.camera: origin at the image's top-left corner, x right, y down.
`view_proj` is `camera.projection() @ camera.view` (column vectors, OpenGL clip space), so a
point's pixel is ((ndc_x + 1) / 2 · width, (1 − ndc_y) / 2 · height) and its depth the clip w
(the distance along the view axis). Points behind the camera are never picked.
"""

from __future__ import annotations

import numpy as np

PICK_RADIUS_PX = 10.0
TIE_PX = 1.0  # joints this close to the nearest one's distance count as a tie: the front-most wins


def project_to_pixels(points: np.ndarray, view_proj: np.ndarray, viewport_size: tuple[float, float]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """points (N, 3) world -> (pixels (N, 2), depths (N,)); a depth <= 0 is behind the camera
    (its pixel is NaN)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = np.asarray(view_proj, dtype=np.float64).reshape(4, 4)
    clip = p @ m[:3, :3].T + m[:3, 3]
    w_clip = p @ m[3, :3] + m[3, 3]
    w, h = float(viewport_size[0]), float(viewport_size[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :2] / w_clip[:, None]
    pixels = np.stack([(ndc[:, 0] + 1.0) * 0.5 * w, (1.0 - ndc[:, 1]) * 0.5 * h], axis=1)
    pixels[w_clip <= 0] = np.nan
    return pixels, w_clip


def pick_joint(mouse_xy: tuple[float, float], positions_world: np.ndarray, view_proj: np.ndarray,
               viewport_size: tuple[float, float], radius_px: float = PICK_RADIUS_PX,
               tie_px: float = TIE_PX) -> int | None:
    """The joint whose projection is nearest `mouse_xy` (pixels relative to the image) within
    `radius_px`, or None. Among joints within `tie_px` of the nearest distance (drawn on top of
    one another), the front-most (smallest depth) wins.

    positions_world: (J, 3) joint heads in the frame `view_proj` maps from."""
    if len(positions_world) == 0:
        return None
    pixels, depth = project_to_pixels(positions_world, view_proj, viewport_size)
    dist = np.linalg.norm(pixels - np.asarray(mouse_xy, dtype=np.float64), axis=1)
    ok = np.isfinite(dist) & (depth > 0) & (dist <= radius_px)
    if not ok.any():
        return None
    candidates = np.flatnonzero(ok)
    nearest = dist[candidates].min()
    tied = candidates[dist[candidates] <= nearest + tie_px]
    return int(tied[np.argmin(depth[tied])])

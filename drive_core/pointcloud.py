"""Point-cloud helpers shared by the dataset builder and the rigger."""

from __future__ import annotations

import numpy as np

from drive_core.errors import DriveValueError


def farthest_point_sample(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices (min(count, N),) int64 of a farthest-point sample of points (N, 3), starting at
    index `start`; deterministic. Each new point maximises its distance to those chosen."""
    pts = np.asarray(points, dtype=np.float32)
    n = len(pts)
    if n == 0:
        raise DriveValueError("cannot sample an empty point cloud")
    count = min(int(count), n)
    chosen = np.empty(count, dtype=np.int64)
    nearest = np.full(n, np.inf, dtype=np.float32)
    current = int(start)
    for i in range(count):
        chosen[i] = current
        d = pts - pts[current]
        np.minimum(nearest, np.einsum("ij,ij->i", d, d), out=nearest)
        current = int(np.argmax(nearest))
    return chosen

"""Point-cloud helpers shared by the dataset builder and the rigger."""

from __future__ import annotations

import numpy as np

from drive_core.errors import DriveValueError


def farthest_point_sample(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices (min(count, N),) int64 of a farthest-point sample of points (N, 3), starting at
    index `start`; deterministic. Each new point maximises its distance to those chosen.
    points (D, N, 3) samples D clouds at once in one loop: indices (D, min(count, N))."""
    pts = np.asarray(points, dtype=np.float32)
    batched = pts.ndim == 3
    pts = pts if batched else pts[None]
    d_count, n = pts.shape[:2]
    if n == 0:
        raise DriveValueError("cannot sample an empty point cloud")
    count = min(int(count), n)
    coords = np.ascontiguousarray(pts.transpose(2, 0, 1))  # (3, D, N): one axis at a time, in place
    rows = np.arange(d_count)
    chosen = np.empty((d_count, count), dtype=np.int64)
    nearest = np.full((d_count, n), np.inf, dtype=np.float32)
    squared, term = np.empty((d_count, n), np.float32), np.empty((d_count, n), np.float32)
    current = np.full(d_count, int(start), dtype=np.int64)
    for i in range(count):
        chosen[:, i] = current
        centre = pts[rows, current]  # (D, 3)
        np.subtract(coords[0], centre[:, 0:1], out=squared)
        np.multiply(squared, squared, out=squared)
        for axis in (1, 2):
            np.subtract(coords[axis], centre[:, axis:axis + 1], out=term)
            np.multiply(term, term, out=term)
            np.add(squared, term, out=squared)
        np.minimum(nearest, squared, out=nearest)
        current = np.argmax(nearest, axis=1)
    return chosen if batched else chosen[0]

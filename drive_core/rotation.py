"""Quaternions `(w, x, y, z)` and rotation matrices (column vectors), vectorised over `(...)`."""

from __future__ import annotations

import numpy as np


def normalize_quats(q: np.ndarray) -> np.ndarray:
    """q: (..., 4) -> unit quaternions (..., 4); zero quaternions become the identity."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(norm > 1e-12, q / np.maximum(norm, 1e-12), np.array([1.0, 0.0, 0.0, 0.0]))
    return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """q: (..., 4) wxyz, any length -> rotation matrices (..., 3, 3)."""
    w, x, y, z = np.moveaxis(normalize_quats(q), -1, 0)
    m = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """m: (..., 3, 3) proper rotations -> unit quaternions (..., 4) wxyz with w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate formulas; take the numerically largest pivot per element.
    cands = np.stack(
        [
            np.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - tr, m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0], 1 + 2 * m[..., 1, 1] - tr, m[..., 1, 2] + m[..., 2, 1]], -1),
            np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - tr], -1),
        ],
        axis=-2,
    )
    pivots = np.stack([1 + tr, 1 + 2 * m[..., 0, 0] - tr, 1 + 2 * m[..., 1, 1] - tr, 1 + 2 * m[..., 2, 2] - tr], -1)
    best = np.argmax(pivots, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = normalize_quats(q)
    return np.where(q[..., :1] < 0, -q, q)


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation (3, 3) by `angle` radians about `axis` (3,)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    half = 0.5 * angle
    return quat_to_matrix(np.concatenate([[np.cos(half)], np.sin(half) * axis]))


def polar_rotations(a3: np.ndarray) -> np.ndarray:
    """The rotation R (..., 3, 3) float64 of each A₃ = R P (P symmetric positive semi-definite):
    R = U Vᵀ from the SVD A₃ = U S Vᵀ, with the smallest singular direction flipped where that
    would be a reflection, so det R = +1. a3: (..., 3, 3)."""
    a3 = np.asarray(a3, dtype=np.float64)
    u, _, vt = np.linalg.svd(a3.reshape(-1, 3, 3))
    rot = u @ vt
    flip = np.linalg.det(rot) < 0
    u[flip, :, 2] *= -1.0
    rot[flip] = u[flip] @ vt[flip]
    return rot.reshape(a3.shape)

"""Sparse skin-weight rows: accumulate (point, joint, weight) entries, keep the 4 largest per
point and renormalise. Used wherever weights are gathered from several sources (several
JOINTS_n/WEIGHTS_n sets, the corners of a triangle, neighbouring samples)."""

from __future__ import annotations

import numpy as np
import scipy.sparse

from drive_core.errors import DriveValueError


def top4_rows(point: np.ndarray, joint: np.ndarray, weight: np.ndarray, n_points: int,
              n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """Sum duplicate (point, joint) entries, keep each point's 4 heaviest joints, renormalise.

    point, joint: (K,) integer entries; weight: (K,) non-negative. Returns joint_index (n_points, 4)
    int32 and joint_weight (n_points, 4) float32 (rows sum to 1, unused slots index 0 weight 0).
    A point without positive weight raises DriveValueError; its index is in the message.
    """
    w = np.asarray(weight, dtype=np.float64)
    dense_rows = scipy.sparse.csr_matrix((w, (np.asarray(point), np.asarray(joint))), shape=(n_points, n_joints))
    dense_rows.sum_duplicates()
    dense_rows.eliminate_zeros()
    counts = np.diff(dense_rows.indptr)
    width = max(4, int(counts.max()) if n_points else 4)
    # pad each row's entries into a (n_points, width) table, then take the top 4 per row
    rows = np.repeat(np.arange(n_points), counts)
    cols = np.arange(len(rows)) - np.repeat(dense_rows.indptr[:-1], counts)
    idx = np.zeros((n_points, width), dtype=np.int64)
    val = np.zeros((n_points, width), dtype=np.float64)
    idx[rows, cols], val[rows, cols] = dense_rows.indices, dense_rows.data
    order = np.argsort(-val, axis=1, kind="stable")[:, :4]
    idx, val = np.take_along_axis(idx, order, axis=1), np.take_along_axis(val, order, axis=1)
    sums = val.sum(axis=1, keepdims=True)
    empty = np.flatnonzero(sums[:, 0] <= 0)
    if len(empty):
        raise DriveValueError(f"point {empty[0]} has no positive skin weight ({len(empty)} such points)")
    idx[val == 0] = 0
    return idx.astype(np.int32), (val / sums).astype(np.float32)


def barycentric_rows(joint_index: np.ndarray, joint_weight: np.ndarray, corners: np.ndarray, bary: np.ndarray,
                     n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights of points inside triangles: the corners' rows blended by barycentric weights.

    joint_index, joint_weight: (V, 4) rows of the mesh vertices; corners: (N, 3) vertex indices
    of each point's triangle; bary: (N, 3) its barycentric coordinates. Returns top-4 rows as
    `top4_rows` does."""
    n = len(corners)
    point = np.repeat(np.arange(n), 12)
    joint = np.asarray(joint_index)[corners].reshape(n, 12).ravel()
    weight = (np.asarray(bary, dtype=np.float64)[:, :, None] * np.asarray(joint_weight)[corners]).reshape(n, 12).ravel()
    return top4_rows(point, joint, weight, n, n_joints)

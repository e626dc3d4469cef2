"""Fix the frame of files that are not +Y up (Z-up captures, COLMAP's -Y up, ...)."""

from __future__ import annotations

import numpy as np

from drive_core.errors import DriveValueError

AXES = {"+X": (1, 0, 0), "-X": (-1, 0, 0), "+Y": (0, 1, 0), "-Y": (0, -1, 0), "+Z": (0, 0, 1), "-Z": (0, 0, -1)}


def up_axis_matrix(up: str) -> np.ndarray:
    """(4, 4) proper rotation taking the file's `up` axis ("+Z", "-Y", ...) onto +Y.

    +Z up -> rotate -90° about X (the usual Blender/Z-up convention, front stays in front);
    -Y up -> 180° about X; ±X up -> ∓90° about Z."""
    m = np.eye(4)
    src = axis_vector(up, "up")
    dst = np.array([0.0, 1.0, 0.0])
    if np.allclose(src, dst):
        return m
    if np.allclose(src, -dst):
        m[:3, :3] = np.diag([1.0, -1.0, -1.0])
        return m
    axis = np.cross(src, dst)  # 90° about this axis takes src to dst
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    m[:3, :3] = np.eye(3) + k + k @ k
    return m


def axis_vector(name: str, what: str = "") -> np.ndarray:
    """(3,) float64 unit vector of an axis name ("+Z", "-y", "X"); DriveValueError names `what`."""
    key = name.strip().upper()
    key = key if key[:1] in "+-" else "+" + key
    if key not in AXES:
        raise DriveValueError(f"unknown {what + ' ' if what else ''}axis {name!r}: use one of {', '.join(AXES)}")
    return np.array(AXES[key], dtype=np.float64)


def axes_rotation(up: str, facing: str) -> np.ndarray:
    """(3, 3) proper rotation taking the file's `up` axis to +Y and its `facing` axis (where the
    character looks) to +Z, e.g. a VRM 0.x file is axes_rotation("+Y", "-Z")."""
    u, f = axis_vector(up, "up"), axis_vector(facing, "facing")
    if abs(float(np.dot(u, f))) > 0.5:
        raise DriveValueError(f"the facing axis {facing} must be perpendicular to the up axis {up}")
    # rows are the file-frame vectors that land on +X, +Y, +Z
    return np.stack([np.cross(u, f), u, f])

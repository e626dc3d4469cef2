"""Named views: the rigger's four canonical views and framed views of arbitrary files."""

from __future__ import annotations

import math
import re

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.render.camera import Camera, look_at

#: Yaw of each named view, degrees about +Y; the character faces +Z and its left is +X.
VIEW_YAWS = {"front": 0.0, "left": 90.0, "back": 180.0, "right": 270.0}
#: The rigger's four views, in the order its encoders (and a dataset sample's `views`) take them.
VIEW_NAMES = ("front", "back", "left", "right")

#: The canonical framing: character in the canonical frame (feet y=0, height 1, centred),
#: vertical field of view 30°, the camera 2.4 units from the vertical axis at mid height.
CANONICAL_FOV_Y = math.radians(30.0)
CANONICAL_DISTANCE = 2.4
CANONICAL_TARGET = np.array([0.0, 0.5, 0.0])


def parse_view(spec: str) -> float:
    """'front' | 'back' | 'left' | 'right' | 'orbit:DEG' -> yaw in degrees."""
    if spec in VIEW_YAWS:
        return VIEW_YAWS[spec]
    match = re.fullmatch(r"orbit:(-?\d+(?:\.\d+)?)", spec)
    if not match:
        raise DriveValueError(f"unknown view {spec!r}: use front, back, left, right or orbit:DEG")
    return float(match.group(1))


def _orbit_eye(target: np.ndarray, distance: float, yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    return target + distance * np.array(
        [math.cos(pitch) * math.sin(yaw), math.sin(pitch), math.cos(pitch) * math.cos(yaw)]
    )


def canonical_cameras(width: int = 256, height: int = 256) -> dict[str, Camera]:
    """The four fixed views (front, back, left, right) of a character in the canonical frame."""
    return {
        name: Camera(look_at(_orbit_eye(CANONICAL_TARGET, CANONICAL_DISTANCE, yaw), CANONICAL_TARGET),
                     width, height, CANONICAL_FOV_Y, near=0.05, far=20.0)
        for name, yaw in VIEW_YAWS.items()
    }


def framed_camera(bounds_min, bounds_max, yaw_deg: float, width: int, height: int,
                  pitch_deg: float = 10.0, fov_y: float = math.radians(40.0), margin: float = 1.05) -> Camera:
    """A camera orbiting the centre of the box (3,)-(3,) at `yaw_deg`, far enough that the box's
    bounding sphere fits the narrower image side."""
    lo, hi = np.asarray(bounds_min, dtype=np.float64), np.asarray(bounds_max, dtype=np.float64)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
    half_fov = 0.5 * fov_y if width >= height else math.atan(math.tan(0.5 * fov_y) * width / height)
    distance = margin * radius / math.sin(half_fov)
    target = 0.5 * (lo + hi)
    return Camera(look_at(_orbit_eye(target, distance, yaw_deg, pitch_deg), target), width, height, fov_y,
                  near=max(1e-4, distance - 2 * radius, 1e-3 * distance), far=distance + 4 * radius)

"""Perspective pinhole camera and an orbit/pan/zoom controller, in numpy.

View space follows OpenGL: the camera looks down -Z with +Y up. Pixel coordinates have their
origin at the top-left corner, x right and y down; pixel (row i, column j) has its centre at
(j + 0.5, i + 0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 1.0, 0.0)) -> np.ndarray:
    """World -> view matrix (4, 4) for a camera at `eye` (3,) looking at `target` (3,)."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(forward)
    if norm < 1e-12:
        raise DriveValueError("camera eye and target coincide")
    forward /= norm
    up = np.asarray(up, dtype=np.float64)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight along `up`: pick any perpendicular
        right = np.cross(forward, [0.0, 0.0, 1.0] if abs(forward[2]) < 0.9 else [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    view: (4, 4) world -> view matrix.
    width, height: image size in pixels.
    fov_y: vertical field of view in radians; pixels are square.
    """

    view: np.ndarray
    width: int
    height: int
    fov_y: float = math.radians(40.0)
    near: float = 0.01
    far: float = 1000.0

    def __post_init__(self):
        object.__setattr__(self, "view", np.asarray(self.view, dtype=np.float64).reshape(4, 4))
        if self.width < 1 or self.height < 1:
            raise DriveValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.fov_y < math.pi:
            raise DriveValueError(f"fov_y must be in (0, pi), got {self.fov_y}")

    @classmethod
    def looking_at(cls, eye, target, width: int, height: int, fov_y: float = math.radians(40.0),
                   up=(0.0, 1.0, 0.0), near: float = 0.01, far: float = 1000.0) -> "Camera":
        return cls(look_at(eye, target, up), width, height, fov_y, near, far)

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in world coordinates."""
        return -self.view[:3, :3].T @ self.view[:3, 3]

    @property
    def focal(self) -> tuple[float, float]:
        """(fx, fy) in pixels."""
        f = 0.5 * self.height / math.tan(0.5 * self.fov_y)
        return f, f

    @property
    def principal(self) -> tuple[float, float]:
        """(cx, cy) in pixels."""
        return 0.5 * self.width, 0.5 * self.height

    @property
    def tan_half_fov(self) -> tuple[float, float]:
        """(tan(fov_x / 2), tan(fov_y / 2))."""
        t = math.tan(0.5 * self.fov_y)
        return t * self.width / self.height, t

    def projection(self) -> np.ndarray:
        """(4, 4) OpenGL clip matrix consistent with `project` (for overlays drawn with GL)."""
        fx, fy = self.focal
        n, f = self.near, self.far
        p = np.zeros((4, 4))
        p[0, 0] = 2.0 * fx / self.width
        p[1, 1] = 2.0 * fy / self.height
        p[2, 2] = -(f + n) / (f - n)
        p[2, 3] = -2.0 * f * n / (f - n)
        p[3, 2] = -1.0
        return p

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points: (N, 3) world -> (pixels (N, 2) x right / y down, depths (N,) along the view axis)."""
        p = np.asarray(points, dtype=np.float64) @ self.view[:3, :3].T + self.view[:3, 3]
        depth = -p[:, 2]
        fx, fy = self.focal
        cx, cy = self.principal
        with np.errstate(divide="ignore", invalid="ignore"):
            pixels = np.stack([cx + fx * p[:, 0] / depth, cy - fy * p[:, 1] / depth], axis=1)
        return pixels, depth

    def resized(self, width: int, height: int) -> "Camera":
        return Camera(self.view, width, height, self.fov_y, self.near, self.far)


@dataclass
class OrbitController:
    """Mouse-driven camera: orbit about `target`, pan in the view plane, zoom in distance.

    yaw: radians about +Y, 0 puts the camera on +Z looking at the front of a +Z-facing character.
    pitch: radians above the horizontal, kept inside (-89°, 89°).
    """

    target: np.ndarray
    distance: float = 3.0
    yaw: float = 0.0
    pitch: float = 0.0
    fov_y: float = math.radians(40.0)
    orbit_speed: float = 0.01  # radians per pixel dragged

    def __post_init__(self):
        self.target = np.asarray(self.target, dtype=np.float64).copy()

    @classmethod
    def framing(cls, bounds_min, bounds_max, fov_y: float = math.radians(40.0), margin: float = 1.15) -> "OrbitController":
        """A controller looking at the centre of a box (3,)-(3,) from far enough to see it whole."""
        lo, hi = np.asarray(bounds_min, dtype=np.float64), np.asarray(bounds_max, dtype=np.float64)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
        distance = margin * radius / math.sin(0.5 * fov_y)
        return cls(target=0.5 * (lo + hi), distance=distance, fov_y=fov_y)

    def eye(self) -> np.ndarray:
        cp = math.cos(self.pitch)
        offset = np.array([cp * math.sin(self.yaw), math.sin(self.pitch), cp * math.cos(self.yaw)])
        return self.target + self.distance * offset

    def camera(self, width: int, height: int) -> Camera:
        near = max(1e-4, 1e-3 * self.distance)
        return Camera.looking_at(self.eye(), self.target, width, height, self.fov_y, near=near, far=1e4 * self.distance)

    def orbit(self, dx_pixels: float, dy_pixels: float) -> None:
        """Drag right turns the camera left around the target; drag down raises it."""
        self.yaw -= self.orbit_speed * dx_pixels
        limit = math.radians(89.0)
        self.pitch = min(limit, max(-limit, self.pitch + self.orbit_speed * dy_pixels))

    def pan(self, dx_pixels: float, dy_pixels: float, viewport_height: int) -> None:
        """Move the target so the scene follows the cursor in the view plane."""
        view = self.camera(1, 1).view
        right, up = view[0, :3], view[1, :3]
        metres_per_pixel = 2.0 * self.distance * math.tan(0.5 * self.fov_y) / max(viewport_height, 1)
        self.target = self.target - right * dx_pixels * metres_per_pixel + up * dy_pixels * metres_per_pixel

    def zoom(self, steps: float) -> None:
        """Positive steps move closer (each step 10%)."""
        self.distance = float(np.clip(self.distance * 0.9 ** steps, 1e-4, 1e6))

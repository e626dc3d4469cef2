"""Outer bounds of a body, binned, so hair and clothing can be laid just outside it.

* `DepthField`: the front (largest z) and back (smallest z) of points on a (y, x) grid, for
  things that hang in front of or behind the body (long hair, capes, tails, ribbon tails).
* `RadialField`: the largest distance from a vertical axis per (y, azimuth) cell, for things
  that wrap around it (skirts, coats).
* `SphericalField`: the largest distance from a centre per (elevation, azimuth) cell, for the
  hair cap, hair strand roots and ears on the head.

Every field is dilated by one cell so a query between samples stays outside the surface.
Azimuth is measured about +Y from +Z (the front) towards +X (the character's left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter, minimum_filter, uniform_filter1d


def azimuth(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Angle in [0, 2π) about +Y from +Z towards +X."""
    return np.mod(np.arctan2(x, z), 2 * np.pi)


@dataclass(frozen=True)
class DepthField:
    """front, back: (NY, NX) largest / smallest z per cell (±inf where a column has no points);
    cell (metres) of the grid starting at (y0, x0)."""

    front: np.ndarray
    back: np.ndarray
    y0: float
    x0: float
    cell: float

    @staticmethod
    def build(points: np.ndarray, cell: float = 0.01) -> "DepthField":
        """points: (P, 3)."""
        lo = points.min(axis=0) - cell
        iy = ((points[:, 1] - lo[1]) / cell).astype(np.int64)
        ix = ((points[:, 0] - lo[0]) / cell).astype(np.int64)
        shape = (iy.max() + 2, ix.max() + 2)
        front = np.full(shape, -np.inf)
        back = np.full(shape, np.inf)
        np.maximum.at(front, (iy, ix), points[:, 2])
        np.minimum.at(back, (iy, ix), points[:, 2])
        return DepthField(maximum_filter(front, size=3), minimum_filter(back, size=3), float(lo[1]), float(lo[0]), cell)

    def _cells(self, y: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        iy = np.clip(((np.asarray(y) - self.y0) / self.cell).astype(np.int64), 0, self.front.shape[0] - 1)
        ix = np.clip(((np.asarray(x) - self.x0) / self.cell).astype(np.int64), 0, self.front.shape[1] - 1)
        return iy, ix

    def front_at(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Largest body z at (y, x) (-inf where there is no body)."""
        return self.front[self._cells(y, x)]

    def back_at(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Smallest body z at (y, x) (+inf where there is no body)."""
        return self.back[self._cells(y, x)]


@dataclass(frozen=True)
class RadialField:
    """radius: (NY, NA) largest distance from the axis (cx, cz) per (y, azimuth) cell (0 where
    empty); rows start at y0 and are `cell` metres apart, NA azimuth bins over 2π."""

    radius: np.ndarray
    cx: float
    cz: float
    y0: float
    cell: float

    @staticmethod
    def build(points: np.ndarray, cx: float, cz: float, cell: float = 0.01, bins: int = 72) -> "RadialField":
        """points: (P, 3)."""
        dx, dz = points[:, 0] - cx, points[:, 2] - cz
        y0 = float(points[:, 1].min()) - cell
        iy = ((points[:, 1] - y0) / cell).astype(np.int64)
        ia = (azimuth(dx, dz) / (2 * np.pi) * bins).astype(np.int64) % bins
        radius = np.zeros((iy.max() + 2, bins))
        np.maximum.at(radius, (iy, ia), np.hypot(dx, dz))
        return RadialField(maximum_filter(radius, size=3, mode=("nearest", "wrap")), cx, cz, y0, cell)

    def at(self, y: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Largest radius at heights y and azimuths theta (broadcast)."""
        bins = self.radius.shape[1]
        iy = np.clip(((np.asarray(y) - self.y0) / self.cell).astype(np.int64), 0, self.radius.shape[0] - 1)
        ia = (np.asarray(theta) / (2 * np.pi) * bins).astype(np.int64) % bins
        return self.radius[iy, ia]


@dataclass(frozen=True)
class SphericalField:
    """radius: (NE, NA) smoothed largest distance from `center` (3,) per (elevation, azimuth)
    cell; elevations span [-π/2, π/2], azimuths [0, 2π). Empty cells take their neighbours'."""

    radius: np.ndarray
    center: np.ndarray

    @staticmethod
    def build(points: np.ndarray, center: np.ndarray, bins: int = 36) -> "SphericalField":
        """points: (P, 3); bins: azimuth cells (elevation gets half as many)."""
        d = points - center
        r = np.linalg.norm(d, axis=1)
        elev = np.arcsin(np.clip(d[:, 1] / np.maximum(r, 1e-9), -1, 1))
        ne = bins // 2
        ie = np.clip(((elev + np.pi / 2) / np.pi * ne).astype(np.int64), 0, ne - 1)
        ia = (azimuth(d[:, 0], d[:, 2]) / (2 * np.pi) * bins).astype(np.int64) % bins
        radius = np.zeros((ne, bins))
        np.maximum.at(radius, (ie, ia), r)
        while np.any(radius == 0):  # fill holes from the neighbours
            grown = maximum_filter(radius, size=3, mode=("nearest", "wrap"))
            radius = np.where(radius == 0, grown, radius)
        radius = maximum_filter(radius, size=3, mode=("nearest", "wrap"))
        radius = uniform_filter1d(uniform_filter1d(radius, 3, axis=0, mode="nearest"), 3, axis=1, mode="wrap")
        return SphericalField(radius, np.asarray(center, dtype=np.float64))

    def at(self, elevation: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Radius at (elevation, azimuth), bilinear in the cell centres (broadcast)."""
        ne, na = self.radius.shape
        fe = np.clip((np.asarray(elevation) + np.pi / 2) / np.pi * ne - 0.5, 0, ne - 1)
        fa = np.asarray(theta) / (2 * np.pi) * na - 0.5
        e0 = np.minimum(fe.astype(np.int64), ne - 2)
        a0 = np.floor(fa).astype(np.int64)
        te, ta = fe - e0, fa - a0
        a0, a1 = a0 % na, (a0 + 1) % na
        r = self.radius
        return ((1 - te) * ((1 - ta) * r[e0, a0] + ta * r[e0, a1])
                + te * ((1 - ta) * r[e0 + 1, a0] + ta * r[e0 + 1, a1]))

    def point(self, elevation: np.ndarray, theta: np.ndarray, offset: np.ndarray | float = 0.0) -> np.ndarray:
        """(..., 3) points at `offset` metres outside the field's surface."""
        elevation, theta = np.broadcast_arrays(np.asarray(elevation, dtype=np.float64),
                                               np.asarray(theta, dtype=np.float64))
        r = self.at(elevation, theta) + offset
        ce = np.cos(elevation)
        return self.center + np.stack([r * ce * np.sin(theta), r * np.sin(elevation), r * ce * np.cos(theta)], axis=-1)

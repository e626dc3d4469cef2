"""A long prop held in a hand (a staff): splats added to a character, for checking how the rigger
copes with what stretches a character's bounds past its body (bench/props.py, tests)."""

from __future__ import annotations

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.sh import SH_C0

STAFF_SPLATS = 2500
#: Fractions of the staff's length in front of and behind the hand.
STAFF_AHEAD, STAFF_BEHIND = 0.75, 0.25
STAFF_RGB = (0.45, 0.3, 0.15)


def with_staff(g: Gaussians, hand: np.ndarray, direction: np.ndarray, length: float, radius: float,
               rng: np.random.Generator) -> Gaussians:
    """g with a staff through `hand` (3,): a cylinder of STAFF_SPLATS brown splats (each a sphere
    of half the radius) along unit-normalised `direction` (3,), `length` long (STAFF_AHEAD of it
    ahead of the hand), of `radius`; the same units as g's means."""
    direction = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    across = np.cross(direction, [0.0, 1.0, 0.0])
    across = across / np.linalg.norm(across) if np.linalg.norm(across) > 1e-9 else np.array([1.0, 0.0, 0.0])
    up = np.cross(direction, across)
    along = rng.uniform(-STAFF_BEHIND, STAFF_AHEAD, STAFF_SPLATS) * length
    around = rng.uniform(0.0, 2.0 * np.pi, STAFF_SPLATS)
    points = (np.asarray(hand, np.float64) + along[:, None] * direction
              + radius * (np.cos(around)[:, None] * across + np.sin(around)[:, None] * up))
    source = g.subset(rng.integers(0, len(g), STAFF_SPLATS))
    sh = np.zeros_like(source.sh)
    sh[:, 0] = (np.array(STAFF_RGB) - 0.5) / SH_C0
    staff = source.replace(means=points.astype(np.float32), sh=sh,
                           log_scales=np.full((STAFF_SPLATS, 3), np.log(0.5 * radius), np.float32))
    return Gaussians.concat([g, staff])

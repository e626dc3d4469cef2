"""Spring-bone settings of a rig's secondary chains (the VRM SpringBone parameters) and each
group's defaults. A core type: rig files, VRM import and the simulation (drive_core.animation.springs)
all use it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError


@dataclass(frozen=True)
class SpringParams:
    """VRM SpringBone parameters, read at the reference step H_REF = 1/60 s (see
    drive_core.animation.springs). stiffness: pull toward the rest direction; drag: share of the tail's velocity lost per H_REF, 0..1; gravity_power: pull along
    gravity_dir (3,) (normalised); hit_radius: the tail's collision radius, metres."""

    stiffness: float = 1.0
    drag: float = 0.4
    gravity_power: float = 0.0
    gravity_dir: tuple[float, float, float] = (0.0, -1.0, 0.0)
    hit_radius: float = 0.02

    def __post_init__(self):
        d = np.asarray(self.gravity_dir, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise DriveValueError("SpringParams.gravity_dir must be a non-zero (3,) vector")
        object.__setattr__(self, "gravity_dir", tuple(float(v) for v in d / np.linalg.norm(d)))
        if not 0.0 <= self.drag <= 1.0:
            raise DriveValueError(f"SpringParams.drag must be in 0..1, got {self.drag}")
        for name in ("stiffness", "gravity_power", "hit_radius"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise DriveValueError(f"SpringParams.{name} must be finite and >= 0, got {value}")


_DEFAULTS = {
    "hair": SpringParams(stiffness=0.8, drag=0.4, gravity_power=0.05, hit_radius=0.015),
    "cloth": SpringParams(stiffness=1.5, drag=0.5, gravity_power=0.3, hit_radius=0.02),
    "accessory": SpringParams(stiffness=1.0, drag=0.4, gravity_power=0.1, hit_radius=0.02),
}


def default_params(group: str) -> SpringParams:
    """Defaults for a group: hair soft with little gravity; cloth (skirts) stiffer, heavier,
    with a larger hit radius; accessories in between."""
    if group not in _DEFAULTS:
        raise DriveValueError(f"no spring defaults for group {group!r}: use {', '.join(_DEFAULTS)}")
    return _DEFAULTS[group]

"""Motion clips: a joint hierarchy with per-frame local rotations, forward kinematics, resampling.

Joint j's parent is `parents[j]` (-1 only for joint 0, the root) and always comes before it, so a
forward pass over the joints visits parents first. A joint's local transform in frame t is
`T(translation) · R(rotation)` (column vectors): the rotation is relative to the rest pose (the
BVH zero pose, whose bones are the `offsets`), and the translation is the joint's offset from its
parent unless the clip animates it:

* the root's translation is `root_translation[t]` (its `offsets[0]` only describes the rest pose);
* a joint in `joint_translations` uses `joint_translations[j][t]` in place of `offsets[j]`;
* every other joint uses `offsets[j]`.

All lengths are metres.
"""

from __future__ import annotations

import re
import types
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.rotation import normalize_quats, quat_to_matrix

_ANKLE = re.compile(r"foot|ankle", re.IGNORECASE)
_NOT_ANKLE = re.compile(r"toe|end|tip|index|finger", re.IGNORECASE)
_UPPER_LEG = re.compile(r"up_?leg|upper_?leg|thigh|hip(?!s|_?joint)", re.IGNORECASE)
#: Joints walked up from an ankle looking for the upper leg (ankle, knee and a twist bone or two).
_MAX_LEG_SEGMENTS = 4


@dataclass(frozen=True, eq=False)
class Motion:
    """A skeletal animation clip.

    joint_names: J names (unique). parents: (J,) int32, -1 for joint 0 only, parents first.
    offsets: (J, 3) float32 rest offsets from the parent, metres (offsets[0]: the root's rest
    position). rotations: (T, J, 4) float32 local rotations, unit quaternions wxyz relative to the
    rest pose. root_translation: (T, 3) float32 root position per frame, metres. fps: frames per
    second. end_sites: joint index -> (3,) float32 offset of that joint's BVH End Site (a tip with
    no joint of its own). joint_translations: non-root joint index -> (T, 3) float32 per-frame local
    translation that replaces the joint's offset (BVH position channels on a non-root joint).
    source_scale: metres per unit of the file the clip was read from (1.0 when not read from one).
    Arrays are copied and made read-only; rotations are normalised.
    """

    joint_names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    rotations: np.ndarray
    root_translation: np.ndarray
    fps: float
    end_sites: Mapping[int, np.ndarray] = field(default_factory=dict)
    joint_translations: Mapping[int, np.ndarray] = field(default_factory=dict)
    source_scale: float = 1.0

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        count = len(names)
        if count == 0:
            raise DriveValueError("Motion needs at least one joint")
        if len(set(names)) != count:
            raise DriveValueError("Motion joint names must be unique")
        parents = _frozen(self.parents, np.int32, (count,), "parents")
        if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, count)):
            raise DriveValueError("parents must be -1 for joint 0 only and point to earlier joints")
        offsets = _frozen(self.offsets, np.float32, (count, 3), "offsets")
        try:
            rotations = np.asarray(self.rotations, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DriveValueError(f"rotations: {exc}") from None
        if rotations.ndim != 3 or rotations.shape[1:] != (count, 4) or rotations.shape[0] < 1:
            raise DriveValueError(f"rotations must be (T>=1, {count}, 4), got {rotations.shape}")
        frames = rotations.shape[0]
        if not np.all(np.isfinite(rotations)) or np.any(np.linalg.norm(rotations, axis=-1) < 1e-6):
            raise DriveValueError("rotations must be finite, non-zero quaternions")
        rotations = _frozen(normalize_quats(rotations), np.float32, (frames, count, 4), "rotations")
        root = _frozen(self.root_translation, np.float32, (frames, 3), "root_translation")
        fps = float(self.fps)
        if not np.isfinite(fps) or fps <= 0:
            raise DriveValueError(f"fps must be positive and finite, got {self.fps}")
        scale = float(self.source_scale)
        if not np.isfinite(scale) or scale <= 0:
            raise DriveValueError(f"source_scale must be positive and finite, got {self.source_scale}")
        sites = _frozen_map(self.end_sites, range(count), (3,), "end_sites")
        moved = _frozen_map(self.joint_translations, range(1, count), (frames, 3), "joint_translations")
        for name, value in (("joint_names", names), ("parents", parents), ("offsets", offsets),
                            ("rotations", rotations), ("root_translation", root), ("fps", fps),
                            ("source_scale", scale), ("end_sites", sites), ("joint_translations", moved)):
            object.__setattr__(self, name, value)

    @property
    def frame_count(self) -> int:
        """T, the number of frames."""
        return int(self.rotations.shape[0])

    @property
    def duration(self) -> float:
        """T / fps seconds (each frame lasts one frame time)."""
        return self.frame_count / self.fps

    def local_translations(self, frames=None) -> np.ndarray:
        """(F, J, 3) float32 local translation of every joint in the selected frames (see the
        module docstring). frames: None (all), an index, a slice or an index array."""
        idx = self._frame_index(frames)
        out = np.broadcast_to(self.offsets, (len(idx),) + self.offsets.shape).copy()
        out[:, 0] = self.root_translation[idx]
        for j, values in self.joint_translations.items():
            out[:, j] = values[idx]
        return out

    def global_transforms(self, frames=None) -> np.ndarray:
        """(F, J, 4, 4) float32 joint-to-world matrices (column vectors) by forward kinematics.
        frames: None (all), an index, a slice or an index array."""
        idx = self._frame_index(frames)
        local = np.zeros((len(idx), len(self.joint_names), 4, 4))
        local[..., :3, :3] = quat_to_matrix(self.rotations[idx].astype(np.float64))
        local[..., :3, 3] = self.local_translations(idx)
        local[..., 3, 3] = 1.0
        world = np.empty_like(local)
        world[:, 0] = local[:, 0]
        for j in range(1, len(self.joint_names)):
            world[:, j] = world[:, self.parents[j]] @ local[:, j]
        return world.astype(np.float32)

    def global_positions(self, frames=None) -> np.ndarray:
        """(F, J, 3) float32 world joint positions. frames: as for `global_transforms`."""
        return np.ascontiguousarray(self.global_transforms(frames)[..., :3, 3])

    def resampled(self, fps: float) -> "Motion":
        """The clip sampled at `fps`: rotations by slerp, translations linearly, between the
        neighbouring source frames. It covers the span from the first to the last source frame and
        never extrapolates, so it has floor((T - 1) · fps / self.fps) + 1 frames."""
        fps = float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise DriveValueError(f"fps must be positive and finite, got {fps}")
        last = self.frame_count - 1
        count = int(np.floor(last * fps / self.fps + 1e-9)) + 1
        src = np.minimum(np.arange(count) * (self.fps / fps), last)
        i0 = np.floor(src).astype(np.int64)
        i1 = np.minimum(i0 + 1, last)
        w = (src - i0)[:, None]

        def lerp(values: np.ndarray) -> np.ndarray:
            return (1 - w) * values[i0] + w * values[i1]

        return Motion(
            self.joint_names, self.parents, self.offsets,
            _slerp(self.rotations[i0].astype(np.float64), self.rotations[i1].astype(np.float64), w[:, :, None]),
            lerp(self.root_translation.astype(np.float64)), fps, self.end_sites,
            {j: lerp(v.astype(np.float64)) for j, v in self.joint_translations.items()}, self.source_scale,
        )

    def subclip(self, start: int, stop: int) -> "Motion":
        """Frames start..stop-1 (slice semantics, negative indices allowed); must be non-empty."""
        idx = np.arange(self.frame_count)[start:stop]
        if len(idx) == 0:
            raise DriveValueError(f"subclip({start}, {stop}) of {self.frame_count} frames is empty")
        return Motion(
            self.joint_names, self.parents, self.offsets, self.rotations[idx], self.root_translation[idx],
            self.fps, self.end_sites, {j: v[idx] for j, v in self.joint_translations.items()}, self.source_scale,
        )

    def _frame_index(self, frames) -> np.ndarray:
        if frames is None:
            return np.arange(self.frame_count)
        try:
            idx = np.atleast_1d(np.arange(self.frame_count)[frames])
        except IndexError as exc:
            raise DriveValueError(f"bad frame selection for {self.frame_count} frames: {exc}") from None
        return idx


def leg_length(joint_names: Sequence[str], parents: np.ndarray, offsets: np.ndarray) -> float | None:
    """Rest length of the leg from hip to ankle, in the units of `offsets` (J, 3), or None.

    Legs are found by name: from each joint named like an ankle (Foot/Ankle, not Toe/End), the
    offsets are summed walking up until a joint named like an upper leg (UpLeg/UpperLeg/Thigh/Hip,
    not Hips/HipJoint), at most four bones; the result is the mean over the legs found. Without
    such names it is the longest root-to-leaf chain going down: the largest sum, over the paths
    from the root, of the lengths of the bones pointing within 60 degrees of straight down (-Y).
    """
    parents = np.asarray(parents)
    lengths = np.linalg.norm(np.asarray(offsets, dtype=np.float64), axis=-1)
    legs = []
    for ankle, name in enumerate(joint_names):
        if not _ANKLE.search(name) or _NOT_ANKLE.search(name):
            continue
        total, j = 0.0, ankle
        for _ in range(_MAX_LEG_SEGMENTS):
            total += lengths[j]
            j = int(parents[j])
            if j < 0:
                break
            if _UPPER_LEG.search(joint_names[j]):
                legs.append(total)
                break
    legs = [leg for leg in legs if leg > 0]
    if legs:
        return float(np.mean(legs))
    down = np.asarray(offsets, dtype=np.float64)[:, 1] < -0.5 * lengths
    chain = np.zeros(len(joint_names))
    for j in range(1, len(joint_names)):
        chain[j] = chain[parents[j]] + (lengths[j] if down[j] else 0.0)
    best = float(chain.max())
    return best if best > 0 else None


def _slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions q0, q1 (..., 4) with weights w (..., 1)."""
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1 - w, np.sin((1 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    return normalize_quats(a * q0 + b * q1)


def _frozen(value, dtype, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A read-only copy of `value` as `dtype`, checked to have `shape` and finite entries."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise DriveValueError(f"{name}: {exc}") from None
    if arr.shape != shape:
        raise DriveValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise DriveValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


def _frozen_map(value: Mapping, keys: range, shape: tuple[int, ...], name: str) -> Mapping[int, np.ndarray]:
    """A read-only {int: float32 array of `shape`} with keys in `keys`, sorted by key."""
    out = {}
    if not all(isinstance(key, (int, np.integer)) for key in value):
        raise DriveValueError(f"{name}: keys must be joint indices")
    for key in sorted(value):
        if int(key) not in keys:
            raise DriveValueError(f"{name}: joint index {key} out of range {keys.start}..{keys.stop - 1}")
        out[int(key)] = _frozen(value[key], np.float32, shape, f"{name}[{key}]")
    return types.MappingProxyType(out)

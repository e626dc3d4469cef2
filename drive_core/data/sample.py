"""One training character and its on-disk encoding (a dataset sample file, `.npz`).

A sample file holds, in the character's canonical frame (feet y=0, height 1, centred):

| key | shape, dtype | meaning |
|---|---|---|
| means | (N, 3) float32 | every Gaussian's centre |
| log_scales, quats, opacity_logits, sh_dc | (N, 3), (N, 4), (N,), (N, 3) float16 | the rest of the Gaussians (SH degree 0) |
| fps_index | (P,) int32 | farthest-point sample of the opaque means (the rigger's input points) |
| views | (4, H, W, 3) uint8 | front, back, left, right canonical renders (drive_core.render.views) |
| joint_names | (J,) str | joint names, body joints first in BODY_JOINTS order |
| joint_parents | (J,) int16 | parent index, -1 for the root |
| joints | (J, 3) float32 | rest joint heads |
| joint_groups | (J,) uint8 | index into drive_core.skeleton.GROUPS |
| skin_index, skin_weight | (N, 4) int16, (N, 4) float16 | top-4 weights per Gaussian (renormalised on load) |
| frame_scale, frame_offset | (), (3,) float64 | canonical = scale * (file + offset) |
| description | () str | JSON: where the character came from and what it wears |
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import CanonicalFrame, Gaussians
from drive_core.atomic import atomic_output
from drive_core.pointcloud import farthest_point_sample
from drive_core.rig import Rig, SkinWeights
from drive_core.skeleton import GROUPS, Skeleton
from drive_core.render.offscreen import render_images, to_uint8
from drive_core.render.views import VIEW_NAMES, canonical_cameras

SAMPLE_KEYS = ("means", "log_scales", "quats", "opacity_logits", "sh_dc", "fps_index", "views", "joint_names",
               "joint_parents", "joints", "joint_groups", "skin_index", "skin_weight", "frame_scale", "frame_offset",
               "description")


@dataclass(frozen=True)
class CharacterSample:
    """A rigged character in its own units (metres, +Y up, facing +Z).

    gaussians: N splats. skeleton: J joints. skin: weights over gaussians.means (N points).
    description: JSON-serialisable facts (source, hair and clothing kinds, ...)."""

    gaussians: Gaussians
    skeleton: Skeleton
    skin: SkinWeights
    description: dict = field(default_factory=dict)

    def __post_init__(self):
        if len(self.skin) != len(self.gaussians):
            raise DriveValueError(f"skin covers {len(self.skin)} points but there are {len(self.gaussians)} Gaussians")
        if len(self.skin) and self.skin.joint_index.max() >= len(self.skeleton):
            raise DriveValueError("skin refers to joints outside the skeleton")


@dataclass(frozen=True)
class DatasetSample:
    """A sample read back from disk, in the canonical frame (see the module docstring)."""

    gaussians: Gaussians
    fps_index: np.ndarray
    views: np.ndarray
    skeleton: Skeleton
    skin: SkinWeights
    frame: CanonicalFrame
    description: dict

    def rig_in_file_units(self) -> tuple[Gaussians, Rig]:
        """The character and its ground-truth rig mapped back out of the canonical frame."""
        g = self.gaussians.transformed(self.frame.inverse_matrix)
        skin = SkinWeights(g.means, self.skin.joint_index, self.skin.joint_weight)
        return g, Rig(self.skeleton.transformed(self.frame.inverse_matrix), skin, source=self.description.get("source", ""))


def encode_sample(sample: CharacterSample, view_size: int = 128, points: int = 2048,
                  min_opacity: float = 0.1) -> dict[str, np.ndarray]:
    """Put a character in its canonical frame, render the four views, sample points; returns the
    arrays of a sample file."""

    frame = sample.gaussians.canonical_frame()
    g = sample.gaussians.transformed(frame.matrix)
    skeleton = sample.skeleton.transformed(frame.matrix)
    cams = canonical_cameras(view_size, view_size)
    views = np.stack([to_uint8(img) for img in render_images(g, [cams[name] for name in VIEW_NAMES])])
    opaque = np.flatnonzero(g.opacities >= min_opacity)
    if len(opaque) == 0:
        opaque = np.arange(len(g))
    fps = opaque[farthest_point_sample(g.means[opaque], points)]
    return {
        "means": g.means.astype(np.float32),
        "log_scales": g.log_scales.astype(np.float16),
        "quats": g.unit_quats.astype(np.float16),
        "opacity_logits": np.clip(g.opacity_logits, -60000, 60000).astype(np.float16),
        "sh_dc": g.sh[:, 0, :].astype(np.float16),
        "fps_index": fps.astype(np.int32),
        "views": views,
        "joint_names": np.array(skeleton.names, dtype=str),
        "joint_parents": skeleton.parents.astype(np.int16),
        "joints": skeleton.positions.astype(np.float32),
        "joint_groups": np.array([GROUPS.index(x) for x in skeleton.groups], dtype=np.uint8),
        "skin_index": sample.skin.joint_index.astype(np.int16),
        "skin_weight": sample.skin.joint_weight.astype(np.float16),
        "frame_scale": np.float64(frame.scale),
        "frame_offset": np.asarray(frame.offset, dtype=np.float64),
        "description": np.array(json.dumps(sample.description, sort_keys=True)),
    }


def write_sample(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """Write a sample file atomically (compressed npz)."""
    with atomic_output(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)


def read_sample(path: str | os.PathLike) -> DatasetSample:
    """Read a sample file; problems raise DriveFormatError naming it."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in SAMPLE_KEYS if k not in data.files]
            if missing:
                raise DriveFormatError(path, f"not a dataset sample: missing {', '.join(missing)}")
            a = {k: data[k] for k in SAMPLE_KEYS}
    except FileNotFoundError:
        raise DriveFormatError(path, "no such sample file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DriveFormatError(path, f"not a readable sample file: {exc}") from None
    try:
        n = len(a["means"])
        g = Gaussians(a["means"], a["log_scales"].astype(np.float32), a["quats"].astype(np.float32),
                      a["opacity_logits"].astype(np.float32), a["sh_dc"].astype(np.float32).reshape(n, 1, 3))
        skeleton = Skeleton(tuple(str(s) for s in a["joint_names"]), a["joint_parents"].astype(np.int32), a["joints"],
                            tuple(GROUPS[i] for i in a["joint_groups"]))
        w = a["skin_weight"].astype(np.float32)
        w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-12)  # float16 storage: renormalise
        skin = SkinWeights(g.means, a["skin_index"].astype(np.int32), w)
        frame = CanonicalFrame(float(a["frame_scale"]), a["frame_offset"].astype(np.float64))
        return DatasetSample(g, a["fps_index"].astype(np.int64), a["views"], skeleton, skin, frame,
                             json.loads(str(a["description"])))
    except (DriveValueError, IndexError, ValueError, json.JSONDecodeError) as exc:
        raise DriveFormatError(path, f"inconsistent sample: {exc}") from None

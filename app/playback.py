"""Motion playback, with no GL and no imgui: a baked clip (every frame's skinning matrices) and
the play head over it.

Baking (`bake_clip`) is done by the library: `clip_for_rig` retargets the BVH onto the rig and
runs its spring bones, `skinning_matrices` turns every frame into (J, 4, 4) matrices. The
studio uploads `Playback.matrices()` to the renderer whenever `pose_key` changes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drive_core.workflows.character import clip_for_rig
from drive_core.pose import skinning_matrices, skinning_matrices_in_frame
from drive_core.rig import Rig
from drive_core.resources import asset_path

BAKE_FPS = 30.0
SPEED_RANGE = (0.25, 2.0)


def bundled_clips() -> list[Path]:
    """The .bvh clips shipped in assets/motions, by name (empty when the install has none)."""
    folder = asset_path("motions")
    return sorted(folder.glob("*.bvh")) if folder.is_dir() else []


@dataclass(frozen=True)
class BakedClip:
    """path: the BVH. matrices: (F, J, 4, 4) float32 skinning matrices in the rig's (file's) frame."""

    path: Path
    matrices: np.ndarray
    fps: float

    @property
    def frames(self) -> int:
        return len(self.matrices)


def bake_clip(rig: Rig, bvh_path: str | os.PathLike, fps: float = BAKE_FPS) -> BakedClip:
    """Retarget the BVH onto `rig` (spring bones baked in, with the rig's own spring settings) and
    precompute every frame's skinning matrices. Raises DriveError for a bad or incompatible file.
    Safe on a worker thread."""
    motion = clip_for_rig(rig.skeleton, bvh_path, fps=fps, points=rig.skin.points, springs=rig.springs)
    return BakedClip(Path(bvh_path), skinning_matrices(motion, rig.skeleton), float(motion.fps))


class Playback:
    """The play head. At rest (no clip, or after `reset`) `pose_key` is None and the splats show
    unskinned; otherwise it is (clip serial, frame) and changes exactly when the pose does."""

    def __init__(self):
        self.clip: BakedClip | None = None
        self.time = 0.0  # seconds into the clip
        self.playing = False
        self.loop = True
        self.speed = 1.0
        self.at_rest = True
        self._serial = 0

    # ------------------------------------------------------------------ control
    def set_clip(self, clip: BakedClip) -> None:
        """Show `clip`'s first frame, paused."""
        self.clip, self.time, self.playing, self.at_rest = clip, 0.0, False, False
        self._serial += 1

    def clear(self) -> None:
        self.clip, self.time, self.playing, self.at_rest = None, 0.0, False, True

    def play(self) -> None:
        if self.clip is None:
            return
        if not self.loop and self.frame >= self.clip.frames - 1:
            self.time = 0.0  # at the end of a one-shot clip: play again from the start
        self.playing, self.at_rest = True, False

    def pause(self) -> None:
        self.playing = False

    def seek(self, frame: int) -> None:
        """Scrub to `frame` (clamped), leaving play/pause as it is."""
        if self.clip is None:
            return
        self.time = min(max(int(frame), 0), self.clip.frames - 1) / self.clip.fps
        self.at_rest = False

    def reset(self) -> None:
        """Stop and return to the rest pose."""
        self.time, self.playing, self.at_rest = 0.0, False, True

    def set_speed(self, speed: float) -> None:
        self.speed = min(max(float(speed), SPEED_RANGE[0]), SPEED_RANGE[1])

    def advance(self, seconds: float) -> None:
        """Move the play head by `seconds` of wall time (scaled by `speed`) while playing."""
        if not self.playing or self.clip is None:
            return
        duration = self.clip.frames / self.clip.fps
        self.time += max(seconds, 0.0) * self.speed
        if self.time >= duration:
            if self.loop:
                self.time %= duration
            else:
                self.time, self.playing = (self.clip.frames - 1) / self.clip.fps, False

    # ------------------------------------------------------------------ what to show
    @property
    def frame(self) -> int:
        if self.clip is None:
            return 0
        return min(int(self.time * self.clip.fps + 1e-6), self.clip.frames - 1)

    @property
    def pose_key(self) -> tuple[int, int] | None:
        if self.clip is None or self.at_rest:
            return None
        return (self._serial, self.frame)

    def matrices(self, orientation: np.ndarray | None = None) -> np.ndarray | None:
        """(J, 4, 4) skinning matrices of the current frame for splats shown under `orientation`
        (the document's file-to-studio rotation: the rig lives in the file's frame), or None at rest."""
        if self.pose_key is None:
            return None
        m = self.clip.matrices[self.frame]
        if orientation is None or np.allclose(orientation, np.eye(4)):
            return m
        return skinning_matrices_in_frame(m, orientation)

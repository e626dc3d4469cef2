"""Motion playback, with no GL and no imgui: a clip (every frame's pose on the rig) and the play
head over it.

A clip plays while it is being made. `ClipStream.run` (on a worker) reads the motion file,
retargets it onto the rig and hands over a `StreamedClip` whose first frame is ready at once; the
spring bones are then simulated a chunk at a time (`simulate_chunks`) ahead of the play head,
which waits at the last simulated frame should it ever catch up. A clip keeps the poses (local
rotations, root) at the file's own frame rate and makes the skinning matrices of the frame shown
(`matrices_at`). `BakedClip` is a clip given as matrices. The studio uploads
`Playback.matrices()` to the renderer whenever `pose_key` changes.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_core.animation.colliders import body_colliders
from drive_core.animation.springs import simulate_chunks
from drive_core.motion import Motion
from drive_core.pose import skeleton_motion, skinning_matrices, skinning_matrices_in_frame
from drive_core.rig import Rig
from drive_core.resources import asset_path
from drive_core.workflows.character import retargeted_clip

SPEED_RANGE = (0.25, 2.0)
#: Seconds of clip the spring simulation keeps ahead of a playing play head at full speed...
LEAD_S = 4.0
#: ...beyond which it runs only this many times faster than the clip plays (resting between
#: chunks), leaving the cores to the window; a paused clip is simulated at full speed.
PACE = 2.0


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

    @property
    def ready(self) -> int:
        return self.frames

    def matrices_at(self, frame: int) -> np.ndarray:
        return self.matrices[frame]


@dataclass(eq=False)
class StreamedClip:
    """A clip on the rig whose frames come in while it plays. motion: the retargeted Motion over
    the rig's joints (secondary joints not yet simulated). rotations: (F, J, 4) float32 local
    rotations, frames below `ready` final (the worker writes a chunk, then moves `ready`)."""

    path: Path
    motion: Motion
    rig: Rig
    rotations: np.ndarray = field(init=False)
    ready: int = 0
    _shown: tuple[int, np.ndarray] | None = field(default=None, init=False)

    def __post_init__(self):
        self.rotations = np.array(self.motion.rotations)

    @property
    def frames(self) -> int:
        return self.motion.frame_count

    @property
    def fps(self) -> float:
        return self.motion.fps

    def add(self, start: int, rotations: np.ndarray) -> None:
        """Frames start.. (n, J, 4) from the simulation (worker thread)."""
        self.rotations[start:start + len(rotations)] = rotations
        self.ready = start + len(rotations)

    def matrices_at(self, frame: int) -> np.ndarray:
        """(J, 4, 4) float32 skinning matrices of a ready frame (the last one asked for is kept)."""
        if self._shown is None or self._shown[0] != frame:
            pose = skeleton_motion(self.rig.skeleton, self.rotations[frame:frame + 1],
                                   self.motion.root_translation[frame:frame + 1], self.fps)
            self._shown = frame, skinning_matrices(pose, self.rig.skeleton)[0]
        return self._shown[1]


class ClipStream:
    """One motion file being put on a rig on a worker (`run`); `clip` is set once it is
    retargeted (its first frame ready), and `cancel` stops the simulation between chunks.
    play_head, playing: the frame shown and whether it plays (the studio sets them), for pacing
    the simulation (LEAD_S, PACE)."""

    def __init__(self, rig: Rig, path: str | os.PathLike):
        self.rig, self.path = rig, Path(path)
        self.clip: StreamedClip | None = None
        self.play_head, self.playing = 0, False
        self._cancelled = threading.Event()

    def cancel(self) -> None:
        self._cancelled.set()

    def run(self) -> StreamedClip | None:
        """Read, retarget, then simulate chunk by chunk. Raises DriveError for a bad or
        incompatible file. Returns the clip (None when cancelled)."""
        motion = retargeted_clip(self.rig.skeleton, self.path)
        clip = StreamedClip(self.path, motion, self.rig)
        colliders = body_colliders(self.rig.skeleton, self.rig.skin.points if self.rig.skin is not None else None)
        started = time.perf_counter()
        for start, rotations in simulate_chunks(motion, self.rig.skeleton, self.rig.springs, colliders=colliders):
            if self._cancelled.is_set():
                return None
            clip.add(start, rotations)
            if self.clip is None:
                self.clip = clip
            ahead = (clip.ready - self.play_head) / clip.fps
            rest = len(rotations) / clip.fps / PACE - (time.perf_counter() - started)
            time.sleep(max(rest, 0.0) if self.playing and ahead > LEAD_S else 0.0)  # sleep(0): the window's turn
            started = time.perf_counter()
        return clip


class Playback:
    """The play head. At rest (no clip, or after `reset`) `pose_key` is None and the splats show
    unskinned; otherwise it is (clip serial, frame) and changes exactly when the pose does."""

    def __init__(self):
        self.clip: BakedClip | StreamedClip | None = None
        self.time = 0.0  # seconds into the clip
        self.playing = False
        self.loop = True
        self.speed = 1.0
        self.at_rest = True
        self._serial = 0

    # ------------------------------------------------------------------ control
    def set_clip(self, clip: BakedClip | StreamedClip) -> None:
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
        """Scrub to `frame` (clamped to the frames ready), leaving play/pause as it is."""
        if self.clip is None:
            return
        self.time = min(max(int(frame), 0), max(self.clip.ready, 1) - 1) / self.clip.fps
        self.at_rest = False

    def reset(self) -> None:
        """Stop and return to the rest pose."""
        self.time, self.playing, self.at_rest = 0.0, False, True

    def set_speed(self, speed: float) -> None:
        self.speed = min(max(float(speed), SPEED_RANGE[0]), SPEED_RANGE[1])

    def advance(self, seconds: float) -> None:
        """Move the play head by `seconds` of wall time (scaled by `speed`) while playing; it
        waits at the last frame ready of a clip still being simulated."""
        if not self.playing or self.clip is None:
            return
        duration = self.clip.frames / self.clip.fps
        self.time += max(seconds, 0.0) * self.speed
        if self.clip.ready < self.clip.frames:
            self.time = min(self.time, (max(self.clip.ready, 1) - 1) / self.clip.fps)
        elif self.time >= duration:
            if self.loop:
                self.time %= duration
            else:
                self.time, self.playing = (self.clip.frames - 1) / self.clip.fps, False

    # ------------------------------------------------------------------ what to show
    @property
    def frame(self) -> int:
        if self.clip is None:
            return 0
        return min(int(self.time * self.clip.fps + 1e-6), max(self.clip.ready, 1) - 1)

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
        m = self.clip.matrices_at(self.frame)
        if orientation is None or np.allclose(orientation, np.eye(4)):
            return m
        return skinning_matrices_in_frame(m, orientation)

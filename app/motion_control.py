"""What the Motion panel and the viewport's gizmo drive: the clip on the rig (with its spring
bones), the play head over it, and the pose preview on top.

Picking a clip plays it at once: a worker (`ClipStream.run`) retargets it and simulates its
spring bones a chunk at a time while it plays (app/playback.py); picking another one meanwhile
stops that work and starts the new clip. A clip belongs to the skeleton and spring settings it was
made for (`motion_key`): after an edit it is dropped and made again once they stay unchanged for
REBAKE_AFTER_S. `update` shows the clip once its first frame is ready, collects the finished
work, moves the play head and gives the pose to show.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from app.document_state import DocumentState
from app.playback import ClipStream, Playback
from app.pose_preview import PosePreview
from app.worker import BackgroundTask

REBAKE_AFTER_S = 0.5  # a clip is made again once the skeleton stayed unchanged this long


def motion_key(rig) -> tuple:
    """What a clip depends on: the skeleton (by identity: edits make new ones, a new skin does
    not) and the spring settings."""
    return rig.skeleton, tuple(sorted(rig.springs.items()))


def same_motion_rig(a: tuple | None, b: tuple | None) -> bool:
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]


class MotionControl:
    """playback: the play head. preview: the pose preview. last_clip: the clip last picked (made
    again after edits). base_matrices: (J, 4, 4) the shown clip frame's matrices before the pose
    preview (None at rest). typed_bvh: the Motion panel's typed BVH path. first_frame_s: seconds
    from the last pick to its first frame on show (None until then)."""

    def __init__(self, document: DocumentState):
        self.document = document
        self.playback = Playback()
        self.preview = PosePreview()
        self.baker = BackgroundTask("drive-bake")
        self.last_clip: Path | None = None
        self.base_matrices: np.ndarray | None = None
        self.typed_bvh = ""
        self.first_frame_s: float | None = None
        self._stream: ClipStream | None = None  # the clip being made (on the worker)
        self._stream_key: tuple | None = None  # motion_key of the rig it is made for
        self._stream_play = False  # play it once its first frame shows
        self._picked_at = 0.0
        self._queued: tuple[Path, bool] | None = None  # picked while the worker finishes a cancelled clip
        self._clip_key: tuple | None = None  # motion_key of the rig the shown clip was made for
        self._rebake = False  # the clip was dropped by an edit: make it again once edits pause
        self._resume = False  # ... and play it if it was playing
        self._seen_key: tuple | None = None
        self._skeleton_changed_at = 0.0

    @property
    def baking(self) -> bool:
        """The worker is at a clip: reading and retargeting it, then simulating its spring bones
        while it plays (see `loading`)."""
        return self.baker.busy

    @property
    def loading(self) -> bool:
        """A picked clip is being read and retargeted: nothing of it to show yet."""
        return self.baker.busy and not (self._stream is not None and self._stream.clip is not None
                                        and self.playback.clip is self._stream.clip)

    @property
    def progress(self) -> float | None:
        """Share of the shown clip's frames simulated (None: no clip)."""
        clip = self.playback.clip
        return None if clip is None else clip.ready / clip.frames

    @property
    def baking_label(self) -> str:
        return self.baker.label

    def current_clip(self) -> Path | None:
        """The BVH of the clip shown (None: none)."""
        return self.playback.clip.path if self.playback.clip is not None else None

    def bake(self, bvh_path: str | os.PathLike, play: bool = True) -> None:
        """Put a motion file on the rig and show it as soon as its first frame is ready (playing,
        with `play`); the spring bones are simulated while it plays. A clip still being made is
        dropped for it."""
        rig = self.document.state.rig
        if rig is None:
            return
        path = Path(bvh_path).expanduser()
        if self.baker.busy:
            if self._stream is not None:
                self._stream.cancel()
            self._queued = (path, play)
            return
        stream = ClipStream(rig, path)
        self.baker.start(str(path), stream.run)
        self._stream, self._stream_key, self._stream_play = stream, motion_key(rig), play
        self._picked_at = time.monotonic()
        self.first_frame_s = None
        self.last_clip = path
        self.document.state.status = f"Loading {path.name}..."

    def reset_pose(self) -> None:
        """Stop, show the rest pose and drop the pose preview."""
        self.playback.reset()
        self.preview.clear()

    def clear(self) -> None:
        """A different rig: no clip and no pose preview."""
        self.preview.clear()
        self.playback.clear()
        self._rebake = False

    def update(self, seconds: float) -> tuple[tuple | None, np.ndarray | None]:
        """Show a clip whose first frame is ready, collect finished work, drop a clip made for
        another skeleton (making it again once edits pause), move the play head by `seconds`;
        the pose to show: (key, matrices) with the pose preview applied (key None: the rest pose)."""
        state = self.document.state
        rig = state.rig
        now = time.monotonic()
        key = motion_key(rig) if rig is not None else None
        if key is not None and not same_motion_rig(key, self._seen_key):
            self._seen_key, self._skeleton_changed_at = key, now
        self._show_streamed_clip(key)
        self._take_result(key)
        if self.playback.clip is not None and (key is None or not same_motion_rig(key, self._clip_key)):
            self._resume = self.playback.playing
            self.playback.clear()
            self.preview.clear()
            self._rebake = rig is not None
            if self._stream is not None and not same_motion_rig(key, self._stream_key):
                self._stream.cancel()  # no use simulating the rest of it
        editor = state.editor
        if self._queued is not None and not self.baker.busy:
            (path, play), self._queued = self._queued, None
            self.bake(path, play)
        elif self._rebake and self.last_clip is not None and rig is not None and not self.baker.busy \
                and not (editor is not None and editor.dragging) and now - self._skeleton_changed_at > REBAKE_AFTER_S:
            self._rebake = False
            self.bake(self.last_clip, play=self._resume)
        self.playback.advance(seconds)
        if self._stream is not None:
            self._stream.play_head, self._stream.playing = self.playback.frame, self.playback.playing
        doc = state.document
        self.base_matrices = self.playback.matrices(doc.orientation if doc is not None else None)
        sk = self.document.overlay_skeleton()
        shown = self.base_matrices
        if sk is not None and shown is not None and len(shown) == len(sk):
            shown = self.preview.apply(shown, sk.positions, sk.parents)
        pose = self.playback.pose_key
        return (None if pose is None else (*pose, self.preview.revision)), shown

    def _show_streamed_clip(self, key: tuple | None) -> None:
        """Put the clip being made on the play head once its first frame is ready."""
        stream = self._stream
        if stream is None or stream.clip is None or self.playback.clip is stream.clip or self._queued is not None:
            return
        if not same_motion_rig(key, self._stream_key):  # edited meanwhile: this clip is stale
            stream.cancel()
            self._stream, self._rebake = None, key is not None
            return
        self.playback.set_clip(stream.clip)
        self._clip_key = self._stream_key
        self.preview.clear()
        self.first_frame_s = time.monotonic() - self._picked_at
        if self._stream_play:
            self.playback.play()
        self.document.state.status = f"Playing {stream.path.name} (simulating the spring bones...)"

    def _take_result(self, key: tuple | None) -> None:
        result = self.baker.poll()
        if result is None:
            return
        state = self.document.state
        stream, self._stream = self._stream, None
        if result.error is not None:
            state.report_error(result.error, "Cannot play motion")
        elif result.value is not None and stream is not None and self.playback.clip is result.value:
            clip = result.value
            state.status = f"{Path(result.label).name}: {clip.frames} frames simulated in {result.seconds:.2f} s"
        elif result.value is not None and key is not None and not same_motion_rig(key, self._stream_key):
            self._rebake = True  # finished for a rig edited since

    def shutdown(self) -> None:
        if self._stream is not None:
            self._stream.cancel()
        self.baker.shutdown()

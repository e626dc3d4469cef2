"""What the Motion panel and the viewport's gizmo drive: the clip baked onto the rig (with its
spring bones), the play head over it, and the pose preview on top.

A baked clip belongs to the skeleton and spring settings it was baked for (`motion_key`): after an
edit it is dropped and baked again once they stay unchanged for REBAKE_AFTER_S. Baking runs on a
worker (`bake`); `update` collects it, moves the play head and gives the pose to show.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from app.document_state import DocumentState
from app.playback import Playback, bake_clip
from app.pose_preview import PosePreview
from app.worker import BackgroundTask

REBAKE_AFTER_S = 0.5  # a clip is baked again once the skeleton stayed unchanged this long


def motion_key(rig) -> tuple:
    """What a baked clip depends on: the skeleton (by identity: edits make new ones, a new skin
    does not) and the spring settings."""
    return rig.skeleton, tuple(sorted(rig.springs.items()))


def same_motion_rig(a: tuple | None, b: tuple | None) -> bool:
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]


class MotionControl:
    """playback: the play head. preview: the pose preview. last_clip: the clip last baked (baked
    again after edits). base_matrices: (J, 4, 4) the shown clip frame's matrices before the pose
    preview (None at rest). typed_bvh: the Motion panel's typed BVH path."""

    def __init__(self, document: DocumentState):
        self.document = document
        self.playback = Playback()
        self.preview = PosePreview()
        self.baker = BackgroundTask("drive-bake")
        self.last_clip: Path | None = None
        self.base_matrices: np.ndarray | None = None
        self.typed_bvh = ""
        self._bake_key: tuple | None = None  # motion_key of the rig a bake in flight was made for
        self._clip_key: tuple | None = None  # motion_key of the rig the shown clip was baked for
        self._rebake = False  # the clip was dropped by an edit: bake it again once edits pause
        self._seen_key: tuple | None = None
        self._skeleton_changed_at = 0.0
        self._play_when_baked = False

    @property
    def baking(self) -> bool:
        return self.baker.busy

    @property
    def baking_label(self) -> str:
        return self.baker.label

    def current_clip(self) -> Path | None:
        """The BVH of the clip shown (None: none)."""
        return self.playback.clip.path if self.playback.clip is not None else None

    def bake(self, bvh_path: str | os.PathLike, play: bool = False) -> None:
        """Retarget and bake a BVH onto the rig in the background (ignored while a bake runs);
        with `play`, play it once baked."""
        state = self.document.state
        rig = state.rig
        if rig is None:
            return
        path = Path(bvh_path).expanduser()
        if self.baker.start(str(path), lambda: bake_clip(rig, path)):
            self._bake_key = motion_key(rig)
            self.last_clip = path
            state.status = f"Baking {path.name}..."
        if play:
            self._play_when_baked = True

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
        """Collect bakes, drop a clip baked for another skeleton (baking it again once edits
        pause), move the play head by `seconds`; the pose to show: (key, matrices) with the pose
        preview applied (key None: the rest pose)."""
        state = self.document.state
        rig = state.rig
        now = time.monotonic()
        key = motion_key(rig) if rig is not None else None
        if key is not None and not same_motion_rig(key, self._seen_key):
            self._seen_key, self._skeleton_changed_at = key, now
        self._take_bake_result()
        if self.playback.clip is not None and (key is None or not same_motion_rig(key, self._clip_key)):
            self.playback.clear()
            self.preview.clear()
            self._rebake = rig is not None
        editor = state.editor
        if self._rebake and self.last_clip is not None and rig is not None and not self.baker.busy \
                and not (editor is not None and editor.dragging) and now - self._skeleton_changed_at > REBAKE_AFTER_S:
            self._rebake = False
            self.bake(self.last_clip)
        self.playback.advance(seconds)
        doc = state.document
        self.base_matrices = self.playback.matrices(doc.orientation if doc is not None else None)
        sk = self.document.overlay_skeleton()
        shown = self.base_matrices
        if sk is not None and shown is not None and len(shown) == len(sk):
            shown = self.preview.apply(shown, sk.positions, sk.parents)
        pose = self.playback.pose_key
        return (None if pose is None else (*pose, self.preview.revision)), shown

    def _take_bake_result(self) -> None:
        result = self.baker.poll()
        if result is None:
            return
        state = self.document.state
        rig = state.rig
        if result.error is not None:
            state.report_error(result.error, "Cannot bake motion")
        elif rig is not None and same_motion_rig(motion_key(rig), self._bake_key):
            self.playback.set_clip(result.value)
            self._clip_key = motion_key(rig)
            self.preview.clear()
            clip = result.value
            state.status = f"Baked {Path(result.label).name}: {clip.frames} frames in {result.seconds:.2f} s"
            if self._play_when_baked:
                self._play_when_baked = False
                self.playback.play()
        elif rig is not None:  # edited while baking: the clip is stale
            self._rebake = True

    def shutdown(self) -> None:
        self.baker.shutdown()

"""What the views read and edit of the open work: the loaded file and its rig (`state`, an
AppState), the selected joint, and the rig's undo history. The Outliner, the Inspector, the Edit
menu and the viewport's picking and gizmo go through it.

Edits run the editor's named edit (`AppState.edit`, app/editing.py); a refused one shows its error
in the popup and the work goes on. The studio is told (the callbacks) when the selection should be
revealed in the Outliner, when the rig was replaced (a new file, a loaded or predicted rig: the
clip and the pose preview go) and when undo or redo moved the history (the gizmo lets go).
A whole new skeleton (the density slider's re-decoding, joints re-sampled around the kept ones)
goes in as one undo step (`replace_skeleton`, `accept_resampled`).
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Callable

import numpy as np

from app.rig_worker import PredictedRig
from app.state import AppState, RigInfo, RigRequest
from drive_core.errors import DriveError
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton

EDIT_ERROR = "Cannot edit the rig"


class DocumentState:
    """selected_joint: the joint the Outliner, Inspector and gizmo act on (None: none).
    typed_rig / typed_save: the File panel's rig path and the Rig panel's save path."""

    def __init__(self, state: AppState, reveal: Callable[[int | None], None], rig_replaced: Callable[[], None],
                 history_moved: Callable[[], None]):
        self.state = state
        self.selected_joint: int | None = None
        self.typed_rig = ""
        self.typed_save = ""
        self._reveal, self._rig_replaced, self._history_moved = reveal, rig_replaced, history_moved
        self._overlay: tuple | None = None  # (key, skeleton in the studio's frame)

    # ------------------------------------------------------------------ the rig
    def skeleton(self):
        """The rig's skeleton in the file's frame (what the editor edits), or None."""
        rig = self.state.rig
        return rig.skeleton if rig is not None else None

    def overlay_skeleton(self):
        """The rig's skeleton in the studio's frame (the shown splats'), or None; cached."""
        rig, doc = self.state.rig, self.state.document
        if rig is None or doc is None:
            return None
        key = (self.state.rig_revision, self.state.revision)
        if self._overlay is None or self._overlay[0] != key:
            self._overlay = (key, rig.skeleton.transformed(doc.orientation))
        return self._overlay[1]

    def rig_replaced(self) -> None:
        """A different rig (or none): forget the selection, and tell the studio."""
        self.selected_joint = None
        self._rig_replaced()

    def load_rig(self, path: str | os.PathLike) -> None:
        """Load the rig for the open splats; a bad file or count mismatch shows the error and
        keeps the current document (and rig)."""
        try:
            self.state.load_rig(path)
        except DriveError as exc:
            self.state.report_error(str(exc))
            return
        self.rig_replaced()

    def replace_skeleton(self, skeleton: Skeleton, label: str, skin: SkinWeights | None = None,
                         merge: bool = False) -> None:
        """The editor's `replace_skeleton` (one undo step, file frame); the status names the step."""
        editor = self.state.editor
        before = editor.revision
        editor.replace_skeleton(skeleton, label, skin, merge)
        if editor.revision != before:
            self.state.status = label
        self._check_selection()

    def accept_resampled(self, request: RigRequest, predicted: PredictedRig, load_seconds: float = 0.0) -> bool:
        """Put in a rig re-sampled around `request.keep` (the file-frame skeleton it kept;
        `predicted` is in the studio frame of `request`) as one undo step: the kept joints (every
        joint outside the `request.resample` groups) exactly where they were in the file's frame,
        the skin over the file's means, the samples in rig_info. A result for a file no longer open
        or a skeleton edited meanwhile is discarded (returns False, nothing changes)."""
        state = self.state
        base = request.keep if request.base is None else request.base
        if not state.is_current(request) or state.editor is None or state.editor.skeleton is not base:
            what = "file that is no longer open" if not state.is_current(request) else "skeleton edited meanwhile"
            state.status = f"Discarded the joints re-sampled for a {what}"
            return False
        to_file = np.linalg.inv(request.orientation)
        kept = [n for n, g in zip(request.keep.names, request.keep.groups) if request.fill or g not in request.resample]
        skeleton = _with_positions_of(predicted.rig.skeleton.transformed(to_file), request.keep, kept)
        samples = predicted.samples
        if samples is not None:
            samples = samples.in_frame(to_file)
            if samples.kept is not None:
                samples = replace(samples, kept=_with_positions_of(samples.kept, request.keep, samples.kept.names))
        skin = SkinWeights(state.document.original.means, predicted.rig.skin.joint_index,
                           predicted.rig.skin.joint_weight)
        what = " and ".join(request.resample) if not request.fill else f"{request.resample[0]} chain"
        self.replace_skeleton(skeleton, f"Re-sample {what} (seed {request.seed})", skin)
        state.rig_info = RigInfo(request.steps, request.seed, dict(predicted.timings), predicted.warnings,
                                 load_seconds, request.predictor, samples)
        return True

    def save_rig(self, path: str | os.PathLike) -> None:
        """Write the current rig (NAME.rig.json + .rig.npz); a failure shows the error popup."""
        try:
            saved = self.state.save_rig(path)
        except DriveError as exc:
            self.state.report_error(str(exc), "Cannot save rig")
            return
        self.typed_save = str(saved)

    # ------------------------------------------------------------------ selection and edits
    def select(self, joint: int | None) -> None:
        sk = self.skeleton()
        self.selected_joint = joint if sk is not None and joint is not None and 0 <= joint < len(sk) else None
        self._reveal(self.selected_joint)

    def edit(self, name: str, *args, title: str = EDIT_ERROR, **kwargs) -> bool:
        """Run the editor's `name` edit (AppState.edit); a refused one shows the error and returns False."""
        try:
            self.state.edit(name, *args, **kwargs)
        except DriveError as exc:
            self.state.report_error(str(exc), title)
            return False
        self._check_selection()
        return True

    def _edit_returning(self, name: str, *args, title: str = EDIT_ERROR):
        try:
            result = self.state.edit(name, *args)
        except DriveError as exc:
            self.state.report_error(str(exc), title)
            return None
        self._check_selection()
        return result

    def add_child(self, joint: int) -> None:
        new = self._edit_returning("add_child", joint, title="Cannot add a joint")
        if new is not None:
            self.select(new)

    def insert_in_bone(self, joint: int) -> None:
        new = self._edit_returning("insert_in_bone", joint, title="Cannot insert a joint")
        if new is not None:
            self.select(new)

    def delete_joint(self, joint: int | None = None) -> None:
        """Delete `joint` (default: the selected one); its parent becomes the selection."""
        joint = self.selected_joint if joint is None else joint
        sk = self.skeleton()
        if joint is None or sk is None:
            return
        parent = sk.names[sk.parents[joint]] if sk.parents[joint] >= 0 else None
        if self.edit("delete", joint, title="Cannot delete the joint"):
            sk = self.skeleton()
            self.select(sk.index(parent) if parent in sk.names else None)

    def snap_to_section(self, joint: int) -> None:
        if self.state.document is not None:
            self.edit("snap_to_section", joint, self.state.document.original.means, title="Cannot snap the joint")

    def mirror_of(self, joint: int) -> int | None:
        editor = self.state.editor
        return editor.mirror_of(joint) if editor is not None else None

    # ------------------------------------------------------------------ history
    def undo_label(self) -> str | None:
        """What Undo would undo (None: nothing)."""
        editor = self.state.editor
        return editor.undo_label() if editor is not None and editor.can_undo() else None

    def redo_label(self) -> str | None:
        editor = self.state.editor
        return editor.redo_label() if editor is not None and editor.can_redo() else None

    def undo(self) -> None:
        self._history_moved()
        self.state.undo()
        self._check_selection()

    def redo(self) -> None:
        self._history_moved()
        self.state.redo()
        self._check_selection()

    def _check_selection(self) -> None:
        sk = self.skeleton()
        if self.selected_joint is not None and (sk is None or self.selected_joint >= len(sk)):
            self.selected_joint = None


def _with_positions_of(skeleton: Skeleton, reference: Skeleton, names) -> Skeleton:
    """`skeleton` with the joints named `names` at their positions in `reference` (bit for bit)."""
    positions = skeleton.positions.copy()
    for name in names:
        positions[skeleton.index(name)] = reference.positions[reference.index(name)]
    return Skeleton(skeleton.names, skeleton.parents, positions, skeleton.groups)

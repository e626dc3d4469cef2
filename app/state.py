"""What the studio is editing, with no GL and no imgui: the document, its orientation and its rig.

The viewport notices changes through `AppState.revision` and re-uploads the splats, through
`AppState.rig_revision` (any change of the rig: a new rig, every edit, drag update, undo, redo,
new skin) and redraws the joints, and through `AppState.skin_revision` and re-binds the skin.

A predicted rig (app/rigging.py) is made from the shown Gaussians, in the studio's frame;
`accept_predicted_rig` maps it back to the file's frame, like every rig the state holds.

Editing: whenever there is a rig, `state.editor` is its RigEditor (app/editing.py) and
`state.rig` is `state.editor.rig`. Edit through `state.edit("move", joint, position, mirror=True)`
(any RigEditor method by name; it sets the status line to the step's label) or call
`state.editor` directly: either way `rig_revision` follows. Positions are in the file's frame:
`to_file` / `to_studio` convert points from and to what the viewport shows. `undo()` / `redo()`
report "Undid Move X" in the status. While the skin is stale, `skin_request()` gives what to
hand a ReskinJob, and `apply_skin(revision, skin)` installs its result if the rig has not changed
since. `project_snapshot` / `open_project` go to and from app/project.py's Project.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import os

import numpy as np

from app.editing import RigEditor
from app.project import Project, SourceInfo, clear_recovery, save_project
from app.rig_worker import PREDICTORS
from drive_core.workflows.character import skin_for
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians
from drive_core.rig import Rig, SkinWeights, read_rig, write_rig
from drive_core.rotation import axis_angle_matrix
from drive_core.skeleton import Skeleton

if TYPE_CHECKING:
    from drive_core.rigging.decoding import SecondarySamples

AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def rotation_4x4(axis: str, degrees: float) -> np.ndarray:
    """(4, 4) rotation about the world axis "X", "Y" or "Z" through the origin."""
    m = np.eye(4)
    m[:3, :3] = axis_angle_matrix(np.array(AXES[axis]), np.radians(degrees))
    return m


@dataclass(frozen=True)
class Document:
    """A loaded splat file.

    source: the file it came from.
    original: the Gaussians as read, in the file's frame.
    orientation: (4, 4) rotation from the file's frame to the studio's frame (Y up, facing +Z).
    gaussians: `original.transformed(orientation)`, what is shown and edited.
    """

    source: Path
    original: Gaussians
    orientation: np.ndarray
    gaussians: Gaussians

    @classmethod
    def from_file_data(cls, source: Path, original: Gaussians) -> "Document":
        if len(original) == 0:
            raise DriveValueError(f"{source}: the file holds no splats")
        return cls(source, original, np.eye(4), original)

    def reoriented(self, orientation: np.ndarray) -> "Document":
        """The same file under another orientation (always applied to `original`, so
        repeated turns don't accumulate rounding)."""
        orientation = np.asarray(orientation, dtype=np.float64)
        shown = self.original if np.allclose(orientation, np.eye(4)) else self.original.transformed(orientation)
        return Document(self.source, self.original, orientation, shown)


@dataclass(frozen=True)
class RigRequest:
    """One rig prediction: the shown Gaussians (studio frame) of document `serial` under
    `orientation` (its file -> studio rotation at the start), with the sampler's steps and seed,
    the secondary-joint predictor (PREDICTORS), and for a re-sample the skeleton
    to keep (file frame) with the `resample` groups sampled anew around it."""

    serial: int
    orientation: np.ndarray
    gaussians: Gaussians
    steps: int
    seed: int
    predictor: str = PREDICTORS[0]
    keep: Skeleton | None = None
    resample: tuple[str, ...] = ()
    fill: bool = False  # keep's joints of the resample groups stay too: a region is re-sampled
    base: Skeleton | None = None  # the skeleton keep was cut from (None: keep itself)


@dataclass(frozen=True)
class RigInfo:
    """How the current (predicted) rig was made: seconds per stage, the rigger's warnings, the
    seconds spent loading the models first (0 when they were loaded already), the secondary
    predictor, and the secondary samples behind the rig (file frame; None: none kept), which
    re-decode at another density without the model."""

    steps: int
    seed: int
    timings: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    load_seconds: float = 0.0
    predictor: str = PREDICTORS[0]
    samples: SecondarySamples | None = None


class AppState:
    """The studio's document plus user-facing messages.

    revision: increases whenever `document.gaussians` changes (new file or new orientation).
    rig: the rig skinning the document's splats (in the file's frame), or None: `editor.rig`;
    editor: the RigEditor of the rig (None without one). rig_path: the rig's file.
    rig_revision increases whenever the rig changes (a new rig, every edit; a new document
    drops it); skin_revision whenever its skin weights change. rig_path is None for a predicted
    rig not saved yet; rig_info says how a predicted rig was made (None otherwise).
    project_path: the .drive file the work was opened from or saved to (None: not yet).
    document_serial: increases with every opened file (not with orientation changes).
    status: one line for the status bar. error: the last error a user should see, or None;
    error_title: the kind of failure, for the popup's title.
    """

    def __init__(self):
        self.document: Document | None = None
        self.revision = 0
        self.document_serial = 0
        self.editor: RigEditor | None = None
        self.rig_path: Path | None = None
        self.rig_info: RigInfo | None = None
        self.project_path: Path | None = None
        self._rig_base = 0  # rig_revision = _rig_base + editor.revision
        self._skin_base = 0  # skin_revision = _skin_base + editor.skin_revision
        self._saved: tuple[int, int] | None = None  # (revision, rig_revision) at the last save or open
        self.status = "No file open"
        self.error: str | None = None
        self.error_title = "Cannot open file"

    @property
    def rig(self) -> Rig | None:
        return None if self.editor is None else self.editor.rig

    @property
    def rig_revision(self) -> int:
        return self._rig_base + (0 if self.editor is None else self.editor.revision)

    @property
    def skin_revision(self) -> int:
        return self._skin_base + (0 if self.editor is None else self.editor.skin_revision)

    @property
    def modified(self) -> bool:
        """Whether the document or rig changed since the project was last saved or opened."""
        return self.document is not None and self._saved != (self.revision, self.rig_revision)

    def _install(self, editor: RigEditor | None, path: Path | None = None, info: RigInfo | None = None) -> None:
        """Make `editor` (None: no rig) the rig's editor; rig_revision and skin_revision move on."""
        rig_base, skin_base = self.rig_revision + 1, self.skin_revision + 1
        self.editor, self.rig_path, self.rig_info = editor, path, info
        self._rig_base, self._skin_base = rig_base, skin_base

    def open_document(self, source: Path, gaussians: Gaussians) -> None:
        """Replace the document (a new, unsaved project); raises DriveValueError (and keeps the
        old one) for an empty set."""
        self.document = Document.from_file_data(source, gaussians)
        self.revision += 1
        self.document_serial += 1
        self.project_path, self._saved = None, None
        self.status = f"Opened {source.name}: {len(gaussians):,} splats"
        if self.editor is not None:
            self._install(None)

    def load_rig(self, path: str | os.PathLike) -> None:
        """Read a rig and check it skins the document's splats; raises DriveError (keeping the
        document and any current rig) for a bad file, a rig without skin, or a count mismatch."""
        path = Path(path).expanduser()
        if self.document is None:
            raise DriveValueError("open the splats before loading their rig")
        rig = read_rig(path)
        skin_for(rig, path, len(self.document.original), "splats")
        self._install(RigEditor(rig), path)
        self.status = f"Rig {path.name}: {len(rig.skeleton)} joints skinning {len(rig.skin):,} splats"

    # ------------------------------------------------------------------ predicted rigs
    def rig_request(self, steps: int, seed: int, predictor: str = PREDICTORS[0], keep: Skeleton | None = None,
                    resample: tuple[str, ...] = (), fill: bool = False, base: Skeleton | None = None) -> RigRequest:
        """What to hand the rigger for the document as shown now (keep: file frame); raises
        DriveValueError with no document."""
        if self.document is None:
            raise DriveValueError("open the splats before predicting their rig")
        doc = self.document
        return RigRequest(self.document_serial, doc.orientation.copy(), doc.gaussians, int(steps), int(seed),
                          predictor, keep, tuple(resample), fill, base)

    def is_current(self, request: RigRequest) -> bool:
        """Whether `request`'s file is still the open document (turning it does not matter: the
        rig goes back to the file's frame through the orientation the request was made under)."""
        return self.document is not None and request.serial == self.document_serial

    def accept_predicted_rig(self, request: RigRequest, rig: Rig, timings: dict[str, float] | None = None,
                             warnings=(), load_seconds: float = 0.0,
                             samples: SecondarySamples | None = None) -> bool:
        """Make `rig` (predicted for `request.gaussians`, in the studio's frame, skinning them in
        order) the document's rig, mapped back to the file's frame with the inverse of
        `request.orientation` and skinning `document.original`; its secondary `samples` (studio
        frame) go to rig_info in the file's frame. A result for a file no longer open is
        discarded (returns False, nothing changes)."""
        if not self.is_current(request):
            self.status = "Discarded a rig predicted for a file that is no longer open"
            return False
        doc = self.document
        if rig.skin is None or len(rig.skin) != len(doc.original):
            raise DriveValueError(f"the predicted rig skins {0 if rig.skin is None else len(rig.skin):,} points, "
                                  f"not the document's {len(doc.original):,} splats")
        to_file = np.linalg.inv(request.orientation)
        skin = SkinWeights(doc.original.means, rig.skin.joint_index, rig.skin.joint_weight)
        info = RigInfo(request.steps, request.seed, dict(timings or {}), tuple(warnings), load_seconds,
                       request.predictor, None if samples is None else samples.in_frame(to_file))
        self._install(RigEditor(Rig(rig.skeleton.transformed(to_file), skin, source=str(doc.source))), None, info)
        self.status = (f"Predicted a rig (seed {request.seed}): {len(self.rig.skeleton)} joints skinning "
                       f"{len(skin):,} splats in {sum(self.rig_info.timings.values()):.2f} s")
        return True

    def save_rig(self, path: str | os.PathLike) -> Path:
        """Write the current rig (file frame) to `path` (NAME.rig.json + NAME.rig.npz, atomic);
        raises DriveError for no rig or an unwritable place."""
        if self.rig is None:
            raise DriveValueError("there is no rig to save")
        path = Path(path).expanduser()
        if not path.name.endswith(".rig.json"):
            path = path.with_name(path.name.removesuffix(".json").removesuffix(".rig") + ".rig.json")
        write_rig(path, self.rig)
        self.rig_path = path
        stale = " (its skin weights are not updated for the edits yet)" if self.editor.skin_stale else ""
        self.status = f"Saved the rig to {path}{stale}"
        return path

    # ------------------------------------------------------------------ editing
    def edit(self, name: str, *args, **kwargs):
        """Run the RigEditor edit `name` (move, begin_drag, drag_to, end_drag, cancel_drag,
        snap_to_section, rename, set_group, reparent, add_child, insert_in_bone, delete,
        set_spring_params) with these arguments and return its result; a step sets the status to
        its label. DriveValueError (nothing changes) for a refused edit or no rig."""
        if self.editor is None:
            raise DriveValueError("there is no rig to edit")
        if name not in _EDITS:
            raise DriveValueError(f"unknown rig edit {name!r}: use one of {', '.join(_EDITS)}")
        before = self.editor.revision
        result = getattr(self.editor, name)(*args, **kwargs)
        if name == "cancel_drag":
            self.status = "Cancelled the move"
        elif self.editor.revision != before and self.editor.undo_label():
            self.status = self.editor.undo_label()
        return result

    def undo(self) -> str | None:
        """Undo the last rig edit; returns its label (None: nothing to undo)."""
        label = None if self.editor is None else self.editor.undo()
        self.status = f"Undid {label}" if label else "Nothing to undo"
        return label

    def redo(self) -> str | None:
        label = None if self.editor is None else self.editor.redo()
        self.status = f"Redid {label}" if label else "Nothing to redo"
        return label

    def skin_request(self) -> tuple[Gaussians, Skeleton, int] | None:
        """(document.original, the file-frame skeleton, rig_revision) to hand ReskinJob.request
        while the skin is stale and no joint is being dragged; None otherwise."""
        ed = self.editor
        if ed is None or self.document is None or not ed.skin_stale or ed.dragging:
            return None
        return self.document.original, ed.skeleton, self.rig_revision

    def apply_skin(self, revision: int, skin: SkinWeights) -> bool:
        """Install skin weights computed for `revision` (a skin_request's); returns False (and
        changes nothing) when the rig changed since or a joint is being dragged."""
        ed = self.editor
        if ed is None or revision != self.rig_revision or ed.dragging:
            return False
        ed.set_skin(skin)
        self.status = f"Updated the skin weights of {len(skin):,} splats"
        return True

    def to_file(self, points) -> np.ndarray:
        """(..., 3) float64 points shown in the viewport (studio frame) in the file's frame."""
        return _apply(np.linalg.inv(self._orientation()), points)

    def to_studio(self, points) -> np.ndarray:
        """(..., 3) float64 file-frame points (joints, splat means) as the viewport shows them."""
        return _apply(self._orientation(), points)

    def _orientation(self) -> np.ndarray:
        return np.eye(4) if self.document is None else self.document.orientation

    # ------------------------------------------------------------------ projects
    def project_snapshot(self, camera: dict, motion: str | os.PathLike | None) -> Project:
        """The work as a Project (camera: the UI's JSON-able view; motion: the chosen motion file
        or None); DriveValueError with no document or an unreadable source file."""
        if self.document is None:
            raise DriveValueError("open a file before saving a project")
        ed = self.editor
        return Project(SourceInfo.of(self.document.source), self.document.orientation, self.rig,
                       ed is not None and ed.skin_stale, None if motion is None else Path(motion).absolute(),
                       camera, self.project_path)

    def save_project(self, path: str | os.PathLike, camera: dict, motion: str | os.PathLike | None) -> Path:
        """Write the work to `path` (.drive added when missing), remember it as project_path and
        clear the recovery copies; returns the path written."""
        path = save_project(path, self.project_snapshot(camera, motion))
        self.project_path, self._saved = path, (self.revision, self.rig_revision)
        self.status = f"Saved the project to {path}"
        try:
            clear_recovery()
        except OSError as exc:
            self.status += f" (old recovery copies not removed: {exc.strerror or exc})"
        return path

    def open_project(self, project: Project, gaussians: Gaussians | None = None) -> None:
        """Make `project` the work: its source (`gaussians`, read from the project's source path
        when None), orientation and rig (with its spring settings). Raises DriveError, keeping the current
        work, when the source is missing or unreadable or the rig does not skin it."""
        where = project.path or project.source.path
        if project.source_missing:
            raise DriveValueError(f"{where}: the project's source {project.source.path} is missing: locate it first")
        if gaussians is None:
            gaussians = load_gaussians(project.source.path)
        document = Document.from_file_data(project.source.path, gaussians).reoriented(project.orientation)
        editor = None
        if project.rig is not None:
            if project.rig.skin is not None:
                skin_for(project.rig, where, len(gaussians), "splats")
            editor = RigEditor(project.rig, skin_stale=project.skin_stale)
        self.document = document
        self.revision += 1
        self.document_serial += 1
        self._install(editor)
        self.project_path = project.path
        self._saved = None if project.recovered else (self.revision, self.rig_revision)
        self.status = f"Opened the project {where.name}: {len(gaussians):,} splats" + (
            f", {len(editor.skeleton)} joints" if editor is not None else "")

    def rotate(self, axis: str, degrees: float) -> None:
        """Turn the document about a world axis ("X", "Y", "Z") by `degrees`."""
        if self.document is None:
            return
        self._set_orientation(rotation_4x4(axis, degrees) @ self.document.orientation)

    def reset_orientation(self) -> None:
        if self.document is not None:
            self._set_orientation(np.eye(4))

    def _set_orientation(self, orientation: np.ndarray) -> None:
        self.document = self.document.reoriented(orientation)
        self.revision += 1

    def report_error(self, message: str, title: str = "Cannot open file") -> None:
        """Show `message` in the error popup (titled `title`); the document and rig stay as they are."""
        self.error = message
        self.error_title = title
        self.status = message

    def clear_error(self) -> None:
        self.error = None


#: RigEditor methods `AppState.edit` runs.
_EDITS = ("move", "begin_drag", "drag_to", "end_drag", "cancel_drag", "snap_to_section", "rename", "set_group",
          "reparent", "add_child", "insert_in_bone", "delete", "set_spring_params")


def _apply(matrix: np.ndarray, points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    return p @ matrix[:3, :3].T + matrix[:3, 3]

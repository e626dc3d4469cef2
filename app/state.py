"""What the studio is editing, with no GL and no imgui: the document, its orientation and its rig.

The viewport notices changes through `AppState.revision` and re-uploads the splats, and
through `AppState.rig_revision` and re-binds the skin.

A predicted rig (app/rigging.py) is made from the shown Gaussians, in the studio's frame;
`accept_predicted_rig` maps it back to the file's frame, like every rig the state holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import os

import numpy as np

from drive_core.animation.clip import skin_for
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights, read_rig, write_rig
from drive_core.rotation import axis_angle_matrix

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
    `orientation` (its file -> studio rotation at the start), with the sampler's steps and seed."""

    serial: int
    orientation: np.ndarray
    gaussians: Gaussians
    steps: int
    seed: int


@dataclass(frozen=True)
class RigInfo:
    """How the current (predicted) rig was made: seconds per stage, the rigger's warnings, and
    the seconds spent loading the models first (0 when they were loaded already)."""

    steps: int
    seed: int
    timings: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    load_seconds: float = 0.0


class AppState:
    """The studio's document plus user-facing messages.

    revision: increases whenever `document.gaussians` changes (new file or new orientation).
    rig: the rig skinning the document's splats (in the file's frame), or None; rig_path its file;
    rig_revision increases whenever it changes (a new document drops it). rig_path is None for a
    predicted rig not saved yet; rig_info says how a predicted rig was made (None otherwise).
    document_serial: increases with every opened file (not with orientation changes).
    status: one line for the status bar. error: the last error a user should see, or None;
    error_title: the kind of failure, for the popup's title.
    """

    def __init__(self):
        self.document: Document | None = None
        self.revision = 0
        self.document_serial = 0
        self.rig: Rig | None = None
        self.rig_path: Path | None = None
        self.rig_info: RigInfo | None = None
        self.rig_revision = 0
        self.status = "No file open"
        self.error: str | None = None
        self.error_title = "Cannot open file"

    def open_document(self, source: Path, gaussians: Gaussians) -> None:
        """Replace the document; raises DriveValueError (and keeps the old one) for an empty set."""
        self.document = Document.from_file_data(source, gaussians)
        self.revision += 1
        self.document_serial += 1
        self.status = f"Opened {source.name}: {len(gaussians):,} splats"
        if self.rig is not None:
            self.rig, self.rig_path, self.rig_info = None, None, None
            self.rig_revision += 1

    def load_rig(self, path: str | os.PathLike) -> None:
        """Read a rig and check it skins the document's splats; raises DriveError (keeping the
        document and any current rig) for a bad file, a rig without skin, or a count mismatch."""
        path = Path(path).expanduser()
        if self.document is None:
            raise DriveValueError("open the splats before loading their rig")
        rig = read_rig(path)
        skin_for(rig, path, len(self.document.original), "splats")
        self.rig, self.rig_path, self.rig_info = rig, path, None
        self.rig_revision += 1
        self.status = f"Rig {path.name}: {len(rig.skeleton)} joints skinning {len(rig.skin):,} splats"

    # ------------------------------------------------------------------ predicted rigs
    def rig_request(self, steps: int, seed: int) -> RigRequest:
        """What to hand the rigger for the document as shown now; raises DriveValueError with no document."""
        if self.document is None:
            raise DriveValueError("open the splats before predicting their rig")
        doc = self.document
        return RigRequest(self.document_serial, doc.orientation.copy(), doc.gaussians, int(steps), int(seed))

    def is_current(self, request: RigRequest) -> bool:
        """Whether `request`'s file is still the open document (turning it does not matter: the
        rig goes back to the file's frame through the orientation the request was made under)."""
        return self.document is not None and request.serial == self.document_serial

    def accept_predicted_rig(self, request: RigRequest, rig: Rig, timings: dict[str, float] | None = None,
                             warnings=(), load_seconds: float = 0.0) -> bool:
        """Make `rig` (predicted for `request.gaussians`, in the studio's frame, skinning them in
        order) the document's rig, mapped back to the file's frame with the inverse of
        `request.orientation` and skinning `document.original`. A result for a file no longer
        open is discarded (returns False, nothing changes)."""
        if not self.is_current(request):
            self.status = "Discarded a rig predicted for a file that is no longer open"
            return False
        doc = self.document
        if rig.skin is None or len(rig.skin) != len(doc.original):
            raise DriveValueError(f"the predicted rig skins {0 if rig.skin is None else len(rig.skin):,} points, "
                                  f"not the document's {len(doc.original):,} splats")
        to_file = np.linalg.inv(request.orientation)
        skin = SkinWeights(doc.original.means, rig.skin.joint_index, rig.skin.joint_weight)
        self.rig = Rig(rig.skeleton.transformed(to_file), skin, source=str(doc.source))
        self.rig_path = None
        self.rig_info = RigInfo(request.steps, request.seed, dict(timings or {}), tuple(warnings), load_seconds)
        self.rig_revision += 1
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
        self.status = f"Saved the rig to {path}"
        return path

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

"""What the studio is editing, with no GL and no imgui: the document, its orientation and its rig.

The viewport notices changes through `AppState.revision` and re-uploads the splats, and
through `AppState.rig_revision` and re-binds the skin.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import os

import numpy as np

from drive_core.animation.clip import skin_for
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, read_rig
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


class AppState:
    """The studio's document plus user-facing messages.

    revision: increases whenever `document.gaussians` changes (new file or new orientation).
    rig: the rig skinning the document's splats (in the file's frame), or None; rig_path its file;
    rig_revision increases whenever it changes (a new document drops it).
    status: one line for the status bar. error: the last error a user should see, or None.
    """

    def __init__(self):
        self.document: Document | None = None
        self.revision = 0
        self.rig: Rig | None = None
        self.rig_path: Path | None = None
        self.rig_revision = 0
        self.status = "No file open"
        self.error: str | None = None

    def open_document(self, source: Path, gaussians: Gaussians) -> None:
        """Replace the document; raises DriveValueError (and keeps the old one) for an empty set."""
        self.document = Document.from_file_data(source, gaussians)
        self.revision += 1
        self.status = f"Opened {source.name}: {len(gaussians):,} splats"
        if self.rig is not None:
            self.rig, self.rig_path = None, None
            self.rig_revision += 1

    def load_rig(self, path: str | os.PathLike) -> None:
        """Read a rig and check it skins the document's splats; raises DriveError (keeping the
        document and any current rig) for a bad file, a rig without skin, or a count mismatch."""
        path = Path(path).expanduser()
        if self.document is None:
            raise DriveValueError("open the splats before loading their rig")
        rig = read_rig(path)
        skin_for(rig, path, len(self.document.original), "splats")
        self.rig, self.rig_path = rig, path
        self.rig_revision += 1
        self.status = f"Rig {path.name}: {len(rig.skeleton)} joints skinning {len(rig.skin):,} splats"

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

    def report_error(self, message: str) -> None:
        self.error = message
        self.status = message

    def clear_error(self) -> None:
        self.error = None

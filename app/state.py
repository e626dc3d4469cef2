"""What the studio is editing, with no GL and no imgui: the document and its orientation.

The viewport notices changes through `AppState.revision` and re-uploads the splats.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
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
    status: one line for the status bar. error: the last error a user should see, or None.
    """

    def __init__(self):
        self.document: Document | None = None
        self.revision = 0
        self.status = "No file open"
        self.error: str | None = None

    def open_document(self, source: Path, gaussians: Gaussians) -> None:
        """Replace the document; raises DriveValueError (and keeps the old one) for an empty set."""
        self.document = Document.from_file_data(source, gaussians)
        self.revision += 1
        self.status = f"Opened {source.name}: {len(gaussians):,} splats"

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

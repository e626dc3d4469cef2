"""What the Export window drives: exports of the character as shown (its orientation and the rig
as edited) on an ExportJob (app/exporting.py), their progress and Cancel, and the clips they can
carry. A refused export shows its error in the popup.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from app.exporting import ExportJob, VideoSettings, character_as_shown, export_bvh, export_glb, export_rig
from app.state import AppState
from drive_core.errors import DriveError

EXPORT_ERROR = "Cannot export"


class Exporter:
    """clips: the clip library. current_clip: the clip the Motion panel shows (None: none)."""

    def __init__(self, state: AppState, clips: Callable[[], list[Path]], current_clip: Callable[[], Path | None]):
        self.state = state
        self.job = ExportJob()
        self.clip_library, self.current_clip = clips, current_clip

    @property
    def ready(self) -> bool:
        """There are splats and a rig to export."""
        return self.state.rig is not None and self.state.document is not None

    def source(self) -> Path | None:
        """The open file (the default export paths sit beside it), or None."""
        doc = self.state.document
        return doc.source if doc is not None else None

    def _character(self):
        doc, rig = self.state.document, self.state.rig
        if doc is None or rig is None:
            raise DriveError("open splats and predict or load a rig before exporting")
        return character_as_shown(doc.gaussians, rig, doc.orientation)

    def export_video(self, settings: Callable[[], VideoSettings]) -> None:
        """A video or PNG frames with the `settings()` the window holds (DriveError: refused)."""
        try:
            chosen = settings()
            character = self._character()
        except DriveError as exc:
            self.state.report_error(str(exc), EXPORT_ERROR)
            return
        if self.job.start_video(character, chosen):
            self.state.status = f"Exporting {chosen.output}..."

    def _export(self, label: str, work) -> None:
        try:
            character = self._character()
        except DriveError as exc:
            self.state.report_error(str(exc), EXPORT_ERROR)
            return
        if self.job.start(label, lambda: work(character)):
            self.state.status = f"Exporting {label}..."

    def export_rig_file(self, base: str) -> None:
        rig = self.state.rig
        if base and rig is not None:
            path = Path(base + ".rig.json").expanduser()
            self._export(str(path), lambda c: f"Wrote {export_rig(rig, path)}")

    def export_glb_file(self, base: str, clip: Path | None) -> None:
        if base:
            path = Path(base + ".glb").expanduser()
            self._export(str(path), lambda c: f"Wrote {path} ({export_glb(c, path, clip)['joints']} joints)")

    def export_bvh_file(self, base: str, clip: Path | None) -> None:
        if base and clip is not None:
            path = Path(base + ".bvh").expanduser()
            self._export(str(path), lambda c: f"Wrote {path} ({export_bvh(c, path, clip)} frames)")

    def take_result(self) -> None:
        done = self.job.poll()
        if done is None:
            return
        if done.error is not None:
            self.state.report_error(done.error, EXPORT_ERROR)
        elif done.cancelled:
            self.state.status = f"Export of {Path(done.label).name} cancelled"
        else:
            self.state.status = f"{done.summary} in {done.seconds:.1f} s"

    def shutdown(self) -> None:
        self.job.shutdown()

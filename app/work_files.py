"""The studio's files beyond the document: preferences (recent files, the clip library, toggles),
.drive projects (open, save, a moved source located), and recovery copies (every
AUTOSAVE_S while there is unsaved rig work, and at exit; offered at the next start).

`WorkFiles` holds what the project modals show (app/project_dialogs.py) and does the work on the
studio's state; it never touches GL or imgui.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

from app.playback import bundled_clips
from app.preferences import Preferences
from drive_core.errors import DriveError

if TYPE_CHECKING:
    from app.project import Project
    from app.studio import Studio

AUTOSAVE_S = 60.0
PROJECT_ERROR = "Cannot open project"
SAVE_ERROR = "Cannot save project"


class WorkFiles:
    """persist: read and write preferences and recovery copies (off for smoke runs).

    recovery_offer: a recovery copy to offer (the recovery modal shows while set).
    pending_project: a project whose source file is missing (the locate modal shows while set).
    project_path_action: "open" or "save" while the typed project-path modal shows.
    """

    def __init__(self, studio: "Studio", persist: bool = True):
        self.studio = studio
        self.persist = persist
        self.prefs = Preferences.load() if persist else Preferences()
        self.recovery_offer: Path | None = None
        self.pending_project: "Project | None" = None
        self.locate_error: str | None = None
        self.typed_source = ""
        self.project_path_action: str | None = None
        self.typed_project = ""
        self.focus_project_path = False
        self._loading_project: "Project | None" = None  # its splats are loading
        self._last_autosave = time.monotonic()

    # ------------------------------------------------------------------ preferences
    def save_prefs(self) -> None:
        if not self.persist:
            return
        s = self.studio
        self.prefs.show_skeleton, self.prefs.xray = s.show_skeleton, s.xray
        self.prefs.show_points, self.prefs.mirror_edits = s.show_points, s.mirror_edits
        try:
            self.prefs.save()
        except DriveError as exc:
            s.state.status = f"Preferences not saved: {exc}"

    def remember_file(self, path: Path) -> None:
        self.prefs.add_recent_file(path)
        self.save_prefs()

    def clip_library(self) -> list[Path]:
        """The bundled clips, then the user's BVH files that still exist."""
        user = [Path(p) for p in self.prefs.clips if Path(p).is_file()]
        bundled = bundled_clips()
        return bundled + [p for p in user if p not in bundled]

    def user_clips(self) -> set[Path]:
        return {Path(p) for p in self.prefs.clips}

    def add_clip(self, path: str | os.PathLike) -> None:
        """List a BVH in the clip library (remembered in the preferences)."""
        path = Path(path).expanduser()
        if not path.is_file():
            self.studio.state.report_error(f"{path}: no such file", "Cannot add clip")
            return
        if self.prefs.add_clip(path):
            self.save_prefs()
            self.studio.state.status = f"Added {path.name} to the clip library"

    def remove_clip(self, path: Path) -> None:
        self.prefs.remove_clip(path)
        self.save_prefs()

    # ------------------------------------------------------------------ projects
    def camera_dict(self) -> dict:
        vp = self.studio.viewport
        if vp is None:
            return {}
        c = vp.controller
        return {"target": [float(v) for v in c.target], "distance": float(c.distance), "yaw": float(c.yaw),
                "pitch": float(c.pitch)}

    def motion_path(self) -> Path | None:
        clip = self.studio.playback.clip
        return clip.path if clip is not None else self.studio.last_clip

    def open_project(self, path: str | os.PathLike) -> None:
        """Read a .drive file; its splats load in the background, or its moved source is asked for."""
        from app.project import load_project

        try:
            project = load_project(Path(path).expanduser())
        except DriveError as exc:
            self.studio.state.report_error(str(exc), PROJECT_ERROR)
            return
        if project.path is not None and not project.recovered:
            self.prefs.add_recent_project(project.path)
            self.save_prefs()
        self._start_project(project)

    def _start_project(self, project: "Project") -> None:
        if project.source_missing:
            self.pending_project, self.locate_error = project, None
            self.typed_source = str(project.source.path)
            return
        if self.studio.loader.start(project.source.path):
            self._loading_project = project
            self.studio.state.status = f"Loading {project.source.path}..."

    def locate_source(self, path: str) -> bool:
        """Point the pending project at its source's new place; False (the modal shows why) when unreadable."""
        if self.pending_project is None or not path:
            return False
        try:
            project = self.pending_project.with_source(Path(path).expanduser())
        except DriveError as exc:
            self.locate_error = str(exc)
            return False
        self.pending_project = None
        self._start_project(project)
        if project.source_changed:
            self.studio.state.status = f"{project.source.path.name} differs from the file the project was saved with"
        return True

    def take_loaded(self, path: Path, gaussians) -> bool:
        """A finished load: True when it was a project's splats (the project is opened)."""
        project = self._loading_project
        if project is None or Path(path) != Path(project.source.path):
            return False
        self._loading_project = None
        s = self.studio
        try:
            s.state.open_project(project, gaussians)
        except DriveError as exc:
            s.state.report_error(str(exc), PROJECT_ERROR)
            return True
        s.on_new_rig()
        if project.camera and s.viewport is not None:
            s.pending_camera = dict(project.camera)
        if project.motion is not None and Path(project.motion).is_file():
            s.last_clip = Path(project.motion)
        return True

    def save_project(self, path: str | os.PathLike | None = None) -> None:
        """Save to `path`, or to the project's own file (asks for a path when it has none)."""
        s = self.studio
        target = path if path is not None else s.state.project_path
        if target is None:
            self.ask_project_path("save")
            return
        try:
            saved = s.state.save_project(Path(target).expanduser(), self.camera_dict(), self.motion_path())
        except DriveError as exc:
            s.state.report_error(str(exc), SAVE_ERROR)
            return
        self.prefs.add_recent_project(saved)
        self.save_prefs()

    def ask_project_path(self, action: str) -> None:
        """The typed-path modal for "open" or "save" (the native dialog is the studio's)."""
        self.project_path_action = action
        if action == "save" and not self.typed_project and self.studio.state.document is not None:
            self.typed_project = str(self.studio.state.document.source.with_suffix(".drive"))

    # ------------------------------------------------------------------ recovery
    def check_recovery(self) -> None:
        """At start: offer a recovery copy left by a session that did not end cleanly."""
        if not self.persist:
            return
        from app.project import find_recovery

        self.recovery_offer = find_recovery()

    def recover(self) -> None:
        offer, self.recovery_offer = self.recovery_offer, None
        if offer is not None:
            self.open_project(offer)

    def discard_recovery(self) -> None:
        from app.project import clear_recovery

        self.recovery_offer = None
        clear_recovery()

    def worth_recovering(self) -> bool:
        """Unsaved rig work: edits, or a predicted rig not saved anywhere (a rig file loaded and
        left as it is needs no recovery)."""
        state = self.studio.state
        if state.document is None or state.editor is None or not state.modified:
            return False
        return state.editor.can_undo() or state.rig_path is None

    def autosave(self, now: float | None = None, force: bool = False) -> Path | None:
        """Write a recovery copy every AUTOSAVE_S (or now, with force) while there is unsaved rig work."""
        now = time.monotonic() if now is None else now
        if not self.persist or (not force and now - self._last_autosave < AUTOSAVE_S):
            return None
        self._last_autosave = now
        if not self.worth_recovering():
            return None
        from app.project import write_recovery

        try:
            return write_recovery(self.studio.state.project_snapshot(self.camera_dict(), self.motion_path()))
        except DriveError as exc:
            self.studio.state.status = f"Recovery copy not written: {exc}"
            return None

    def at_exit(self) -> None:
        """Keep unsaved rig work as a recovery copy, else mark the exit clean; save the preferences."""
        if not self.persist:
            return
        self.save_prefs()
        if self.recovery_offer is not None:  # neither recovered nor discarded yet: keep it
            return
        if self.worth_recovering():
            self.autosave(force=True)
            return
        from app.project import clear_recovery

        try:
            clear_recovery()
        except OSError:
            pass

"""The studio's files beyond the document: preferences (recent files, the clip library, toggles),
.drive projects (open, save, a moved source located), and recovery copies (every
AUTOSAVE_S while there is unsaved rig work, and at exit; offered at the next start).

`WorkFiles` holds what the project modals show (app/project_dialogs.py) and does the work on the
open document (app/document_state.py); it never touches GL or imgui.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from app.document_state import DocumentState
from app.loader import BackgroundLoader
from app.motion_control import MotionControl
from app.playback import bundled_clips
from app.preferences import Preferences
from app.view_settings import ViewSettings
from drive_core.errors import DriveError

if TYPE_CHECKING:
    from app.project import Project

AUTOSAVE_S = 60.0
PROJECT_ERROR = "Cannot open project"
SAVE_ERROR = "Cannot save project"


class WorkFiles:
    """prefs: the preferences (with `settings`, the toggles saved in them). persist: read and
    write preferences and recovery copies (off for smoke runs). camera_dict: the view to save with
    a project ({}: none).

    recovery_offer: a recovery copy to offer (the recovery modal shows while set).
    pending_project: a project whose source file is missing (the locate modal shows while set).
    project_path_action: "open" or "save" while the typed project-path modal shows.
    pending_camera: an opened project's saved view, for the viewport once its splats are shown.
    """

    def __init__(self, prefs: Preferences, settings: ViewSettings, document: DocumentState,
                 loader: BackgroundLoader, motion: MotionControl, camera_dict: Callable[[], dict],
                 persist: bool = True):
        self.prefs, self.settings = prefs, settings
        self.document, self.state, self.loader, self.motion = document, document.state, loader, motion
        self.camera_dict = camera_dict
        self.persist = persist
        self.pending_camera: dict | None = None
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
        self.settings.store(self.prefs)
        try:
            self.prefs.save()
        except DriveError as exc:
            self.state.status = f"Preferences not saved: {exc}"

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
            self.state.report_error(f"{path}: no such file", "Cannot add clip")
            return
        if self.prefs.add_clip(path):
            self.save_prefs()
            self.state.status = f"Added {path.name} to the clip library"

    def remove_clip(self, path: Path) -> None:
        self.prefs.remove_clip(path)
        self.save_prefs()

    # ------------------------------------------------------------------ projects
    def motion_path(self) -> Path | None:
        clip = self.motion.current_clip()
        return clip if clip is not None else self.motion.last_clip

    def open_project(self, path: str | os.PathLike) -> None:
        """Read a .drive file; its splats load in the background, or its moved source is asked for."""
        from app.project import load_project

        try:
            project = load_project(Path(path).expanduser())
        except DriveError as exc:
            self.state.report_error(str(exc), PROJECT_ERROR)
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
        if self.loader.start(project.source.path):
            self._loading_project = project
            self.state.status = f"Loading {project.source.path}..."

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
            self.state.status = f"{project.source.path.name} differs from the file the project was saved with"
        return True

    def take_loaded(self, path: Path, gaussians) -> bool:
        """A finished load: True when it was a project's splats (the project is opened)."""
        project = self._loading_project
        if project is None or Path(path) != Path(project.source.path):
            return False
        self._loading_project = None
        try:
            self.state.open_project(project, gaussians)
        except DriveError as exc:
            self.state.report_error(str(exc), PROJECT_ERROR)
            return True
        self.document.rig_replaced()
        if project.camera:
            self.pending_camera = dict(project.camera)
        if project.motion is not None and Path(project.motion).is_file():
            self.motion.last_clip = Path(project.motion)
        return True

    def save_project(self, path: str | os.PathLike | None = None) -> None:
        """Save to `path`, or to the project's own file (asks for a path when it has none)."""
        target = path if path is not None else self.state.project_path
        if target is None:
            self.ask_project_path("save")
            return
        try:
            saved = self.state.save_project(Path(target).expanduser(), self.camera_dict(), self.motion_path())
        except DriveError as exc:
            self.state.report_error(str(exc), SAVE_ERROR)
            return
        self.prefs.add_recent_project(saved)
        self.save_prefs()

    def ask_project_path(self, action: str) -> None:
        """The typed-path modal for "open" or "save" (the native dialog is the studio's)."""
        self.project_path_action = action
        if action == "save" and not self.typed_project and self.state.document is not None:
            self.typed_project = str(self.state.document.source.with_suffix(".drive"))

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
        state = self.state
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
            return write_recovery(self.state.project_snapshot(self.camera_dict(), self.motion_path()))
        except DriveError as exc:
            self.state.status = f"Recovery copy not written: {exc}"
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

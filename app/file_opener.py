"""What the File panel and the File menu open with: the typed path, the background loader and
its progress, the bundled demo, and File > Open (the native dialog, else the typed-path field)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from imgui_bundle import hello_imgui

from app.loader import BackgroundLoader
from app.native_dialogs import NativeDialogs
from app.state import AppState
from drive_core.errors import DriveError
from drive_core.resources import asset_path


def bundled_demo() -> Path | None:
    """The demo character shipped in assets/, or None when this install has none."""
    try:
        path = asset_path("demo", "demo_character.ply")
    except DriveError:
        return None
    return path if path.is_file() else None


class FileOpener:
    """loader: the background load (one at a time). typed_path: the File panel's path field;
    focus_path_input: focus it on the next frame. open_project: how a .drive file opens
    (app/work_files.py)."""

    def __init__(self, state: AppState, dialogs: NativeDialogs, loader: BackgroundLoader,
                 open_project: Callable[[str | os.PathLike], None]):
        self.state = state
        self.dialogs = dialogs
        self.loader = loader
        self.demo_path = bundled_demo()
        self.typed_path = ""
        self.focus_path_input = False
        self._open_project = open_project

    @property
    def busy(self) -> bool:
        return self.loader.busy

    @property
    def loading(self) -> Path:
        """The file being loaded (while `busy`)."""
        return self.loader.path

    def open(self, path: str | os.PathLike) -> None:
        """Start loading `path` in the background (ignored while another load runs); a .drive
        file opens as a project."""
        if str(path).endswith(".drive"):
            self._open_project(path)
        elif self.loader.start(path):
            self.state.status = f"Loading {path}..."

    def browse(self) -> None:
        """The native open dialog where one exists, else focus the typed-path field."""
        if self.dialogs.available:
            self.dialogs.open_splats()
        else:
            hello_imgui.get_runner_params().docking_params.focus_dockable_window("File")
            self.focus_path_input = True

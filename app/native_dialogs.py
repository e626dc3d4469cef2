"""The platform's file dialogs (portable-file-dialogs), where one exists: on Linux it needs a
helper program (zenity, kdialog...); Windows and macOS always have one. Each dialog runs without
blocking the frame; `answers` hands back the ones the user has answered."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from imgui_bundle import portable_file_dialogs as pfd

from drive_core.io import SPLAT_EXTENSIONS
from drive_core.io.mesh import MESH_EXTENSIONS
from drive_core.io.motion_file import MOTION_EXTENSIONS

FILE_FILTERS = ["Splats and meshes", " ".join(sorted({*(f"*{e}" for e in SPLAT_EXTENSIONS + MESH_EXTENSIONS), "meta.json"})),
                "All files", "*"]
RIG_FILTERS = ["Rig files", "*.rig.json", "All files", "*"]
MOTION_FILTERS = ["Motion clips (BVH, VRM Animation)", " ".join(f"*{e}" for e in MOTION_EXTENSIONS), "All files", "*"]
PROJECT_FILTERS = ["DRiVE projects", "*.drive", "All files", "*"]
LINUX_DIALOG_HELPERS = ("zenity", "matedialog", "qarma", "kdialog")  # what portable-file-dialogs runs


def native_dialog_available() -> bool:
    return sys.platform in ("win32", "darwin") or any(shutil.which(h) for h in LINUX_DIALOG_HELPERS)


class NativeDialogs:
    """available: whether dialogs can be shown at all (the panels offer typed paths either way).
    One dialog per purpose at a time: "open", "save-rig", "clip", "open-project", "save-project", "source"."""

    def __init__(self):
        self.available = native_dialog_available()
        self._asked: dict[str, object] = {}  # purpose -> a dialog in flight

    def _ask(self, purpose: str, dialog_factory) -> None:
        if self.available and purpose not in self._asked:
            self._asked[purpose] = dialog_factory()

    def open_splats(self) -> None:
        self._ask("open", lambda: pfd.open_file("Open splats", str(Path.cwd()), FILE_FILTERS))

    def save_rig(self, start: str) -> None:
        self._ask("save-rig", lambda: pfd.save_file("Save rig", start or str(Path.cwd()), RIG_FILTERS))

    def add_clips(self) -> None:
        self._ask("clip", lambda: pfd.open_file("Add motion clips", str(Path.cwd()), MOTION_FILTERS, pfd.opt.multiselect))

    def open_project(self) -> None:
        self._ask("open-project", lambda: pfd.open_file("Open project", str(Path.cwd()), PROJECT_FILTERS))

    def save_project(self) -> None:
        self._ask("save-project", lambda: pfd.save_file("Save project", str(Path.cwd()), PROJECT_FILTERS))

    def locate_source(self) -> None:
        self._ask("source", lambda: pfd.open_file("Locate the source file", str(Path.cwd()), FILE_FILTERS))

    def answers(self) -> list[tuple[str, list[str]]]:
        """(purpose, chosen paths) of every dialog answered since the last call (cancelled ones dropped)."""
        out = []
        for purpose, dialog in list(self._asked.items()):
            if not dialog.ready(0):
                continue
            del self._asked[purpose]
            chosen = dialog.result()
            if chosen:
                out.append((purpose, chosen if isinstance(chosen, list) else [chosen]))
        return out

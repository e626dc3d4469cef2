"""The studio's preferences: recent files, the user's BVH clips and display toggles, kept as a small
JSON file in the user's config folder (beside the window layout, never in the working directory).

The folder is $DRIVE_STUDIO_CONFIG_DIR when set (tests point it at a temporary folder), else the
platform's user config folder: %APPDATA%/drive-studio, ~/Library/Application Support/drive-studio,
or $XDG_CONFIG_HOME/drive-studio (default ~/.config/drive-studio).

A missing or unreadable file gives the defaults (a broken preferences file must never stop the
studio from starting); unknown keys are ignored.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from drive_core.atomic import write_atomic

CONFIG_ENV = "DRIVE_STUDIO_CONFIG_DIR"
APP_FOLDER = "drive-studio"
PREFERENCES_FILE = "preferences.json"
LAYOUT_FILE = "layout.ini"
MAX_RECENT = 10


def config_dir() -> Path:
    """Where the studio keeps its preferences and window layout (not created here)."""
    override = os.environ.get(CONFIG_ENV)
    if override:
        return Path(override).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / APP_FOLDER


def layout_path() -> Path:
    """The HelloImGui ini file (docking layout, window sizes)."""
    return config_dir() / LAYOUT_FILE


def _remember(items: list[str], path: str | os.PathLike, limit: int = MAX_RECENT) -> list[str]:
    """`items` with `path` (absolute) moved to the front, at most `limit` long."""
    entry = str(Path(path).expanduser().resolve())
    return [entry, *[p for p in items if p != entry]][:limit]


@dataclass
class Preferences:
    """recent_files: splat files opened, newest first. recent_projects: .drive projects.
    clips: the user's BVH files listed in the clip library (bundled clips are not stored).
    show_skeleton / xray / show_points / mirror_edits: the display and editing toggles."""

    recent_files: list[str] = field(default_factory=list)
    recent_projects: list[str] = field(default_factory=list)
    clips: list[str] = field(default_factory=list)
    show_skeleton: bool = True
    xray: bool = True
    show_points: bool = False
    mirror_edits: bool = False

    def add_recent_file(self, path: str | os.PathLike) -> None:
        self.recent_files = _remember(self.recent_files, path)

    def add_recent_project(self, path: str | os.PathLike) -> None:
        self.recent_projects = _remember(self.recent_projects, path)

    def add_clip(self, path: str | os.PathLike) -> bool:
        """List a BVH in the clip library; False when it is listed already."""
        entry = str(Path(path).expanduser().resolve())
        if entry in self.clips:
            return False
        self.clips.append(entry)
        return True

    def remove_clip(self, path: str | os.PathLike) -> None:
        entry = str(Path(path))
        self.clips = [c for c in self.clips if c != entry]

    # ------------------------------------------------------------------ file
    @classmethod
    def load(cls, path: Path | None = None) -> "Preferences":
        """Read the preferences (defaults for a missing, unreadable or malformed file)."""
        path = path or config_dir() / PREFERENCES_FILE
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return cls()
        if not isinstance(data, dict):
            return cls()
        prefs = cls()
        for f in fields(cls):
            value = data.get(f.name)
            default = getattr(prefs, f.name)
            if isinstance(default, list) and isinstance(value, list):
                setattr(prefs, f.name, [str(v) for v in value if isinstance(v, str)])
            elif isinstance(default, bool) and isinstance(value, bool):
                setattr(prefs, f.name, value)
        return prefs

    def save(self, path: Path | None = None) -> None:
        """Write the preferences atomically; raises DriveError when the folder is not writable."""
        path = path or config_dir() / PREFERENCES_FILE
        write_atomic(path, [json.dumps(asdict(self), indent=1).encode("utf-8")])


"""`.drive` project files: what the studio needs to resume work on a character.

`NAME.drive` (JSON) holds the source file (absolute path, path relative to the project file,
SHA-256 and size), the orientation, the rig as a rig file's JSON object ("rig": docs/rig_format.md via
drive_core.rig.rig_document, file frame, with its spring settings), whether its skin is stale
("skin_stale"), the chosen motion, the camera (any JSON object the UI gives) and the format
version. `NAME.drive.npz` beside it holds the skin in the rig format's arrays. Both are written
atomically, the npz first.

Opening resolves a moved source (the absolute path, then relative to the project file, then the
same name beside it) and flags a missing or changed one for the UI to ask about
(`Project.source_missing`, `source_changed`, `Project.with_source`).

Recovery copies live under the user state folder (DRIVE_STUDIO_STATE_DIR, else
$XDG_STATE_HOME/drive-studio, else ~/.local/state/drive-studio): the UI writes one every minute
and on exit (`write_recovery`), and after a clean save or exit calls `clear_recovery`, which
removes them and touches the clean-exit marker; `find_recovery` returns one newer than the marker.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.atomic import write_atomic, write_atomic_files
from drive_core.npz import content_digest
from drive_core.rig import Rig, rig_document, rig_from_document, skin_file_bytes

FORMAT = "drive-project"
VERSION = 1
SUFFIX = ".drive"
CLEAN_EXIT_MARKER = "clean-exit"
_KEYS = ("source", "orientation", "rig", "motion", "camera")


class ProjectFileError(DriveFormatError, DriveValueError):
    """A project file cannot be read; the message names the file."""


@dataclass(frozen=True)
class SourceInfo:
    """The splat file a project belongs to: path (absolute), sha256 (hex) and size (bytes) as
    recorded when the project was saved."""

    path: Path
    sha256: str
    size: int

    @staticmethod
    def of(path: str | os.PathLike) -> "SourceInfo":
        """The file as it is now; DriveValueError if it cannot be read."""
        path = Path(path).expanduser().absolute()
        size, digest = file_digest(path)
        return SourceInfo(path, digest, size)


@dataclass(frozen=True)
class Project:
    """source: the recorded source (its path is where it was found on opening, when it was).
    orientation: (4, 4) file -> studio rotation. rig: file-frame rig (skin over the source's
    splats; its springs are the spring overrides) or None; skin_stale: its skin awaits
    recomputation. motion: the chosen motion file or None. camera: JSON-able dict from the UI.
    path: the .drive file this project belongs to (None: not saved yet; not written to the file).
    source_missing / source_changed: set on opening when no file was found at any candidate
    path, or the file found differs from the recorded hash. recovered: read from a recovery copy
    (its changes were never saved). None of the three is written."""

    source: SourceInfo
    orientation: np.ndarray = field(default_factory=lambda: np.eye(4))
    rig: Rig | None = None
    skin_stale: bool = False
    motion: Path | None = None
    camera: Mapping[str, Any] = field(default_factory=dict)
    path: Path | None = None
    source_missing: bool = False
    source_changed: bool = False
    recovered: bool = False

    def __post_init__(self):
        orientation = np.asarray(self.orientation, dtype=np.float64)
        if orientation.shape != (4, 4) or not np.isfinite(orientation).all():
            raise DriveValueError(f"a project's orientation must be a finite (4, 4) matrix, got {orientation.shape}")
        object.__setattr__(self, "orientation", orientation)
        object.__setattr__(self, "camera", dict(self.camera))

    def with_source(self, path: str | os.PathLike) -> "Project":
        """The project pointed at the source's new location; source_changed says whether that
        file differs from the recorded one. DriveValueError if it cannot be read."""
        found = SourceInfo.of(path)
        changed = (found.size, found.sha256) != (self.source.size, self.source.sha256)
        return dataclasses.replace(self, source=dataclasses.replace(self.source, path=found.path),
                                   source_missing=False, source_changed=changed)


_DIGESTS: dict[tuple, str] = {}  # the last file hashed: (path, size, mtime) -> SHA-256


def file_digest(path: Path) -> tuple[int, str]:
    """(size in bytes, SHA-256 hex) of a file, remembered while its size and mtime stay the same."""
    try:
        stat = path.stat()
        key = (str(path), stat.st_size, stat.st_mtime_ns)
        if key not in _DIGESTS:
            h = hashlib.sha256()
            with open(path, "rb") as f:
                for chunk in iter(lambda: f.read(1 << 20), b""):
                    h.update(chunk)
            _DIGESTS.clear()
            _DIGESTS[key] = h.hexdigest()
    except OSError as exc:
        raise DriveValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return stat.st_size, _DIGESTS[key]


# ---------------------------------------------------------------------- writing
def skin_path(path: Path) -> Path:
    return path.with_name(path.name + ".npz")


def save_project(path: str | os.PathLike, project: Project, compress: bool = True) -> Path:
    """Write `path` (".drive" added when missing) and its .npz skin, atomically; returns the path.
    Relative paths are taken from `path`'s folder. compress=False writes the npz faster (recovery)."""
    path = Path(path).expanduser().absolute()
    if path.suffix != SUFFIX:
        path = path.with_name(path.name + SUFFIX)
    _write(path, project, path.parent, compress)
    return path


def _write(path: Path, project: Project, base: Path, compress: bool, recovery: bool = False) -> None:
    """Write the JSON at `path` and the skin beside it as one unit; relative paths from `base`. A recovery
    copy also records the project it belongs to ("recovery_of": its path or null)."""
    rig = project.rig
    doc = {
        "format": FORMAT, "version": VERSION,
        "source": {**_path_entry(project.source.path, base), "sha256": project.source.sha256,
                   "size": project.source.size},
        "orientation": project.orientation.tolist(),
        "rig": None,
        "motion": None if project.motion is None else _path_entry(project.motion, base),
        "camera": project.camera,
    }
    skin = None if rig is None or rig.skin is None else skin_file_bytes(rig.skin, compress)
    if rig is not None:
        npz = None if skin is None else skin_path(path)
        doc["rig"] = rig_document(rig, None if npz is None else npz.name, None if skin is None else content_digest(skin))
        doc["skin_stale"] = bool(project.skin_stale)
    if recovery:
        doc["recovery_of"] = None if project.path is None else str(project.path)
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DriveValueError(f"{path}: the project holds a value JSON cannot store: {exc}") from None
    if skin is None:
        write_atomic(path, [text.encode("utf-8")])
    else:  # the skin first, then the JSON that names its digest
        write_atomic_files([(skin_path(path), skin), (path, text.encode("utf-8"))])


def _path_entry(path: Path, base: Path) -> dict:
    path = Path(path).absolute()
    try:
        relative = os.path.relpath(path, base)
    except ValueError:  # another drive (Windows)
        relative = None
    return {"path": str(path), "relative": relative}


# ---------------------------------------------------------------------- reading
def load_project(path: str | os.PathLike) -> Project:
    """Read a project (or a recovery copy, which keeps the path of the project it belongs to);
    any problem with the files raises ProjectFileError (a DriveValueError) naming the file."""
    path = Path(path).expanduser().absolute()
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ProjectFileError(path, f"cannot read file: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProjectFileError(path, f"not valid JSON (truncated?): {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ProjectFileError(path, f'not a DRiVE project (expected "format": "{FORMAT}")')
    if doc.get("version") != VERSION:
        raise ProjectFileError(path, f"unsupported project version {doc.get('version')!r} "
                                     f"(this reader knows {VERSION})")
    absent = [k for k in _KEYS if k not in doc]
    if absent:
        raise ProjectFileError(path, f"missing {', '.join(repr(k) for k in absent)}")
    try:
        owner = Path(doc["recovery_of"]) if doc.get("recovery_of") is not None else None
        project_path = owner if "recovery_of" in doc else path
        base = (owner or path).parent
        source, missing, changed = _source(doc["source"], base)
        rig, stale = _rig(doc, path)
        motion = None if doc["motion"] is None else _resolve(_obj(doc["motion"], "motion"), base)[0]
        return Project(source, doc["orientation"], rig, stale, motion, _obj(doc["camera"], "camera"),
                       project_path, missing, changed, "recovery_of" in doc)
    except ProjectFileError:
        raise
    except (DriveValueError, TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ProjectFileError(path, f"malformed project: {exc}") from None


def _obj(value, what: str) -> dict:
    if not isinstance(value, dict):
        raise DriveValueError(f'"{what}" must be an object')
    return value


def _resolve(entry: dict, base: Path) -> tuple[Path, list[Path]]:
    """(the first existing candidate, else the recorded absolute path; all candidates): the
    absolute path, the relative path from `base`, the same name in `base`."""
    recorded = Path(entry["path"])
    candidates = [recorded]
    if entry.get("relative"):
        candidates.append((base / entry["relative"]).resolve())
    candidates.append(base / recorded.name)
    return next((c for c in candidates if c.is_file()), recorded), candidates


def _source(entry, base: Path) -> tuple[SourceInfo, bool, bool]:
    """(source info at the first candidate whose contents match, else the first existing one,
    else the recorded path; missing; changed)."""
    entry = _obj(entry, "source")
    size, digest = int(entry["size"]), str(entry["sha256"])
    first, candidates = _resolve(entry, base)
    if not first.is_file():
        return SourceInfo(first, digest, size), True, False
    for c in candidates:
        if c.is_file() and c.stat().st_size == size and file_digest(c)[1] == digest:
            return SourceInfo(c, digest, size), False, False
    return SourceInfo(first, digest, size), False, True


def _rig(doc: dict, path: Path) -> tuple[Rig | None, bool]:
    """(the project's rig in the rig file layout, its skin .npz beside `path`; whether the skin is stale)."""
    if doc["rig"] is None:
        return None, False
    try:
        return rig_from_document(doc["rig"], path), bool(doc.get("skin_stale", False))
    except DriveFormatError as exc:
        where = "rig: " if exc.path == str(path) else ""  # the JSON's rig entry, or the skin file
        raise ProjectFileError(exc.path, where + exc.problem) from None


# ---------------------------------------------------------------------- recovery
def state_dir() -> Path:
    """The studio's user state folder (not created here)."""
    override = os.environ.get("DRIVE_STUDIO_STATE_DIR")
    if override:
        return Path(override).expanduser()
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".local" / "state") / "drive-studio"


def recovery_path(project_path: str | os.PathLike | None) -> Path:
    """Where the recovery copy of the project at `project_path` (None: an unsaved one) goes."""
    folder = state_dir() / "recovery"
    if project_path is None:
        return folder / f"untitled{SUFFIX}"
    project_path = Path(project_path).expanduser().absolute()
    tag = hashlib.sha256(str(project_path).encode("utf-8")).hexdigest()[:12]
    return folder / f"{project_path.name.removesuffix(SUFFIX)}-{tag}{SUFFIX}"


def write_recovery(project: Project) -> Path:
    """Write a recovery copy of `project` (relative paths from its own project file's folder,
    uncompressed skin for speed); returns its path."""
    target = recovery_path(project.path)
    base = project.path.parent if project.path is not None else target.parent
    _write(target, project, base, compress=False, recovery=True)
    return target


def find_recovery() -> Path | None:
    """The newest recovery copy written after the last clean exit (or ever, with no marker)."""
    folder = state_dir() / "recovery"
    copies = sorted(folder.glob(f"*{SUFFIX}"), key=lambda p: p.stat().st_mtime_ns) if folder.is_dir() else []
    if not copies:
        return None
    marker = state_dir() / CLEAN_EXIT_MARKER
    if marker.exists() and marker.stat().st_mtime_ns >= copies[-1].stat().st_mtime_ns:
        return None
    return copies[-1]


def clear_recovery() -> None:
    """After a clean save or exit: remove the recovery copies and touch the clean-exit marker
    (OSError when the state folder cannot be written)."""
    folder = state_dir() / "recovery"
    for p in folder.glob(f"*{SUFFIX}*") if folder.is_dir() else ():
        p.unlink(missing_ok=True)
    state_dir().mkdir(parents=True, exist_ok=True)
    (state_dir() / CLEAN_EXIT_MARKER).touch()

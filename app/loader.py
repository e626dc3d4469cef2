"""Read splat files on a worker thread so the UI keeps drawing; the main thread polls for the result.

Only file reading and decoding run on the worker; the GPU upload happens on the main thread
once `poll` hands the Gaussians over.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from app.worker import BackgroundTask
from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians


@dataclass(frozen=True)
class LoadResult:
    """What one load produced: `gaussians` on success, else `error` (a message for the user)."""

    path: Path
    gaussians: Gaussians | None
    error: str | None
    seconds: float


class BackgroundLoader:
    """One load at a time. `read(path) -> Gaussians` raises DriveError for bad files; any other
    exception is a bug and is re-raised by `poll` on the main thread."""

    def __init__(self, read: Callable[[Path], Gaussians] = load_gaussians):
        self._read = read
        self._task = BackgroundTask("drive-load")
        self.path: Path | None = None
        self.started_at = 0.0

    @property
    def busy(self) -> bool:
        return self._task.busy

    def start(self, path: str | os.PathLike) -> bool:
        """Begin loading `path`; returns False (and does nothing) while another load runs."""
        if self.busy:
            return False
        self.path = Path(path).expanduser()
        self.started_at = time.perf_counter()
        target, read = self.path, self._read
        return self._task.start(str(target), lambda: read(target))

    def poll(self) -> LoadResult | None:
        """The finished load's result, once; None while running or idle."""
        result = self._task.poll()
        if result is None:
            return None
        return LoadResult(Path(result.label), result.value, result.error, result.seconds)

    def shutdown(self) -> None:
        """Stop accepting work without waiting; a read already running still finishes (Python
        waits for it at interpreter exit)."""
        self._task.shutdown()

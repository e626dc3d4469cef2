"""Read splat files on a worker thread so the UI keeps drawing; the main thread polls for the result.

Only file reading and decoding run on the worker; the GPU upload happens on the main thread
once `poll` hands the Gaussians over.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from drive_core.errors import DriveError
from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians


@dataclass(frozen=True)
class LoadResult:
    """What one load produced: `gaussians` on success, else `error` (a message for the user)."""

    path: Path
    gaussians: Gaussians | None
    error: str | None
    seconds: float


def _load(path: Path, read: Callable[[Path], Gaussians]) -> LoadResult:
    start = time.perf_counter()
    try:
        g = read(path)
    except DriveError as exc:
        return LoadResult(path, None, str(exc), time.perf_counter() - start)
    return LoadResult(path, g, None, time.perf_counter() - start)


class BackgroundLoader:
    """One load at a time. `read(path) -> Gaussians` raises DriveError for bad files; any other
    exception is a bug and is re-raised by `poll` on the main thread."""

    def __init__(self, read: Callable[[Path], Gaussians] = load_gaussians):
        self._read = read
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="drive-load")
        self._future: Future[LoadResult] | None = None
        self.path: Path | None = None
        self.started_at = 0.0

    @property
    def busy(self) -> bool:
        return self._future is not None

    def start(self, path: str | os.PathLike) -> bool:
        """Begin loading `path`; returns False (and does nothing) while another load runs."""
        if self.busy:
            return False
        self.path = Path(path).expanduser()
        self.started_at = time.perf_counter()
        self._future = self._pool.submit(_load, self.path, self._read)
        return True

    def poll(self) -> LoadResult | None:
        """The finished load's result, once; None while running or idle."""
        if self._future is None or not self._future.done():
            return None
        future, self._future = self._future, None
        return future.result()

    def shutdown(self) -> None:
        """Stop accepting work without waiting; a read already running still finishes (Python
        waits for it at interpreter exit)."""
        self._pool.shutdown(wait=False, cancel_futures=True)

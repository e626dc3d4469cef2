"""Run one function at a time on a worker thread; the main thread polls for its result.

Used for loading files (app/loader.py) and baking motion clips (retarget + spring bones +
skinning matrices), which take long enough to freeze the UI if done between two frames.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

from drive_core.errors import DriveError


@dataclass(frozen=True)
class TaskResult:
    """What one task produced: `value` on success, else `error` (a message for the user)."""

    label: str
    value: Any
    error: str | None
    seconds: float


def _run(label: str, fn: Callable[[], Any]) -> TaskResult:
    start = time.perf_counter()
    try:
        value = fn()
    except DriveError as exc:
        return TaskResult(label, None, str(exc), time.perf_counter() - start)
    except MemoryError:  # a file asking for more than this machine has: the user's work goes on
        return TaskResult(label, None, f"{label}: out of memory: the file asks for more memory than this machine has",
                          time.perf_counter() - start)
    return TaskResult(label, value, None, time.perf_counter() - start)


class BackgroundTask:
    """One task at a time. `fn()` raises DriveError for bad input (reported as `error`, as is a
    MemoryError); any other
    exception is a bug and is re-raised by `poll` on the main thread.

    executor: run on this shared executor (its owner shuts it down) instead of a thread of its own.
    """

    def __init__(self, name: str = "drive-task", executor: ThreadPoolExecutor | None = None):
        self._own = executor is None
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name) if executor is None else executor
        self._future: Future[TaskResult] | None = None
        self.label = ""

    @property
    def busy(self) -> bool:
        return self._future is not None

    def start(self, label: str, fn: Callable[[], Any]) -> bool:
        """Begin `fn()`; returns False (and does nothing) while another task runs."""
        if self.busy:
            return False
        self.label = label
        self._future = self._pool.submit(_run, label, fn)
        return True

    def poll(self) -> TaskResult | None:
        """The finished task's result, once; None while running or idle."""
        if self._future is None or not self._future.done():
            return None
        future, self._future = self._future, None
        return future.result()

    def shutdown(self) -> None:
        """Stop accepting work without waiting (a shared executor only drops this task's queued run)."""
        if self._own:
            self._pool.shutdown(wait=False, cancel_futures=True)
        elif self._future is not None:
            self._future.cancel()

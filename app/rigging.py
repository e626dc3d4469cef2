"""Rig prediction on a worker thread: the Rigger is loaded once, lazily, on the worker; progress
and cancel go through the rigger's progress callback; the main thread polls for the result.

No GL on the main thread and no imgui here. The rigger renders its four canonical views with
its own headless (EGL) context, which is current only on the thread that created it: every use
of the rigger (prediction here, re-skinning in app/reskin.py) runs on the one `model_thread()`.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache
from typing import Any, Callable

from app.state import RigRequest
from app.worker import BackgroundTask

LOADING_STAGE = "loading models"
WORKER_NICENESS = 5  # the rigging thread's priority below the UI's (Linux)


def default_threads() -> int:
    """Torch threads for the rigger: every core but one, which the UI keeps."""
    return max(1, (os.cpu_count() or 2) - 1)


def lower_thread_priority(niceness: int = WORKER_NICENESS) -> None:
    """Make the calling thread (and the threads it starts later: torch's, Mesa's) yield the CPU
    to the UI thread. Linux applies a thread id's niceness to that thread only; elsewhere this
    does nothing."""
    if sys.platform != "linux":
        return
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), niceness)
    except (AttributeError, OSError):
        pass


@cache
def model_thread() -> ThreadPoolExecutor:
    """The one low-priority thread that runs the rigger, shared by every job that uses it."""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="drive-model", initializer=lower_thread_priority)


@cache
def load_pretrained():
    """The shipped Rigger, loaded once per process (imports torch: call it on `model_thread()`;
    a failed load is tried again next time)."""
    from drive_core.rigging.rigger import Rigger

    return Rigger.from_pretrained(threads=default_threads())


@dataclass(frozen=True)
class RigOutcome:
    """One finished run: `result` (a RigResult, in the request's studio frame) unless cancelled.
    load_seconds: spent loading the models first (0 once they are loaded)."""

    request: RigRequest
    result: Any
    cancelled: bool
    load_seconds: float = 0.0


@dataclass(frozen=True)
class RigDone:
    """What `RigJob.poll` hands over: `outcome`, or `error` (a message for the user)."""

    outcome: RigOutcome | None
    error: str | None
    seconds: float


class RigJob:
    """One prediction at a time.

    load: () -> an object with `rig(gaussians, steps=, seed=, progress=) -> RigResult` (the
    Rigger); called on the worker at the first run, and again after a failed load.
    progress: (stage, fraction) of the run in flight, written by the worker: the stage running
    now (LOADING_STAGE while the models load) and the fraction of the stages done.
    """

    def __init__(self, load: Callable[[], Any] = load_pretrained):
        self._load = load
        self._rigger = None
        self._task = BackgroundTask("drive-rig", executor=model_thread())
        self._cancel = threading.Event()
        self.request: RigRequest | None = None
        self.progress: tuple[str, float] = ("", 0.0)
        self._stages: tuple[str, ...] = ()

    @property
    def busy(self) -> bool:
        return self._task.busy

    @property
    def cancelling(self) -> bool:
        return self.busy and self._cancel.is_set()

    def start(self, request: RigRequest) -> bool:
        """Begin rigging `request.gaussians`; returns False (and does nothing) while a run is in flight."""
        if self.busy:
            return False
        self._cancel.clear()
        self.request = request
        self.progress = (LOADING_STAGE if self._rigger is None else "starting", 0.0)
        return self._task.start(f"rig seed {request.seed}", lambda: self._run(request))

    def cancel(self) -> None:
        """Ask the run in flight to stop after its current stage (its result is dropped either way)."""
        if self.busy:
            self._cancel.set()

    def poll(self) -> RigDone | None:
        """The finished run, once; None while running or idle."""
        done = self._task.poll()
        if done is None:
            return None
        self.request = None
        return RigDone(done.value, done.error, done.seconds)

    def shutdown(self) -> None:
        """Cancel what runs and stop accepting work, without waiting."""
        self._cancel.set()
        self._task.shutdown()

    # ------------------------------------------------------------------ worker thread
    def _on_progress(self, stage: str, fraction: float) -> bool:
        """The rigger's callback, after `stage` finished: show the next one; False stops the run."""
        stages = self._stages
        after = stages.index(stage) + 1 if stage in stages else len(stages)
        self.progress = (stages[after] if after < len(stages) else "done", fraction)
        return not self._cancel.is_set()

    def _run(self, request: RigRequest) -> RigOutcome:
        from drive_core.rigging.rigger import STAGES, RigCancelled

        self._stages = STAGES
        load_seconds = 0.0
        if self._rigger is None:
            start = time.perf_counter()
            self._rigger = self._load()
            load_seconds = time.perf_counter() - start
        if self._cancel.is_set():
            return RigOutcome(request, None, True, load_seconds)
        self.progress = (STAGES[0], 0.0)
        try:
            result = self._rigger.rig(request.gaussians, steps=request.steps or None, seed=request.seed,
                                      progress=self._on_progress)
        except RigCancelled:
            return RigOutcome(request, None, True, load_seconds)
        if self._cancel.is_set():  # cancelled during the last stage: the user no longer wants it
            return RigOutcome(request, None, True, load_seconds)
        return RigOutcome(request, result, False, load_seconds)

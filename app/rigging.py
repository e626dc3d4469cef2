"""Rig prediction in a child process (app/rig_worker.py): the studio sends the shown Gaussians,
the child sends back its progress and the rig; the main thread polls for the result. Cancel ends
the child at once (the document is untouched), and a fresh one starts loading the models for the
next run.

The rigger is also used in this process, for re-skinning after edits (app/reskin.py): the
`load_pretrained` Rigger renders its four canonical views with its own headless (EGL) context,
which is current only on the thread that created it, so every use of it runs on the one
`model_thread()`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cache
from queue import Empty, SimpleQueue
from typing import Any, Callable

from app.rig_worker import (PredictedRig, callable_name, gaussians_arrays, load_rigger, predicted_rig, read_message,
                             rig_options, write_message)
from app.state import RigRequest

LOADING_STAGE = "loading models"
WORKER_NICENESS = 5  # the re-skinning thread's priority below the UI's (Linux)
KILL_WAIT_S = 0.5  # a cancelled child still running after this long is not waited for


def default_threads() -> int:
    """Torch threads for re-skinning in the studio's process: every core but one, which the UI keeps."""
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
    """The one low-priority thread that runs the in-process rigger (re-skinning)."""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="drive-model", initializer=lower_thread_priority)


@cache
def load_pretrained():
    """The shipped Rigger in the studio's process, loaded once (imports torch: call it on
    `model_thread()`; a failed load is tried again next time)."""
    from drive_core.rigging.rigger import Rigger

    return Rigger.from_pretrained(threads=default_threads())


@dataclass(frozen=True)
class RigOutcome:
    """One finished run: `result` (a PredictedRig, in the request's studio frame) unless cancelled.
    load_seconds: spent starting the rigging process and loading the models first (0 when they
    were loaded already)."""

    request: RigRequest
    result: PredictedRig | None
    cancelled: bool
    load_seconds: float = 0.0


@dataclass(frozen=True)
class RigDone:
    """What `RigJob.poll` hands over: `outcome`, or `error` (a message for the user)."""

    outcome: RigOutcome | None
    error: str | None
    seconds: float


class RigProcess:
    """One running `python -m app.rig_worker` and the thread that reads its replies.

    load: "module:callable" the child calls for its rigger. on_reply(process, message) runs on
    the reader thread for every reply, then once with ("exited",) when the child has ended.
    """

    def __init__(self, load: str, on_reply: Callable[["RigProcess", tuple], None]):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))  # this process's modules
        self.started = time.perf_counter()
        self._proc = subprocess.Popen([sys.executable, "-m", "app.rig_worker", "--load", load],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._on_reply = on_reply
        self._send_lock = threading.Lock()
        threading.Thread(target=self._read, name="drive-rig-replies", daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                message = read_message(self._proc.stdout)
            except EOFError:
                break
            self._on_reply(self, message)
        self._proc.stdout.close()
        try:
            self._proc.wait(KILL_WAIT_S)
        except subprocess.TimeoutExpired:
            pass
        self._on_reply(self, ("exited",))

    @property
    def exit_status(self) -> int | None:
        return self._proc.poll()

    def send(self, message: tuple) -> None:
        """Write `message` from a thread of its own: the child reads it once its models are loaded."""

        def write() -> None:
            with self._send_lock:
                try:
                    write_message(self._proc.stdin, message)
                except (OSError, ValueError):  # the child is gone: the reader reports it
                    pass

        threading.Thread(target=write, name="drive-rig-request", daemon=True).start()

    def kill(self) -> None:
        """End the child now (its reader then reports ("exited",))."""
        if self._proc.poll() is None:
            self._proc.kill()


class RigJob:
    """One prediction at a time, in a rigging process kept between runs.

    load: a module-level callable taking a predictor name (app.rig_worker.PREDICTORS) and
    returning an object with `rig(gaussians, steps=, seed=, progress=[, keep=, resample=]) ->
    RigResult` (default: the shipped Rigger); the child imports it and calls it for the default
    predictor when it starts (a new child tries again after a failed load), for another one when
    a request first names it. A request's `keep` (file frame) goes to the rigger in the frame of
    its Gaussians.
    wake: called (from another thread) when the child reports something, so an idle UI draws
    the next frame at once.
    progress: (stage, fraction) of the run in flight: the stage running now (LOADING_STAGE while
    the process starts and loads the models) and the fraction of the stages done.
    """

    def __init__(self, load: Callable[[str], Any] = load_rigger, wake: Callable[[], None] = lambda: None):
        self._load = callable_name(load)
        self.wake = wake
        self._process: RigProcess | None = None
        self._stages: tuple[str, ...] = ()  # the rigger's, once the process is ready
        self._replies: SimpleQueue = SimpleQueue()  # (process, final message) of the run in flight
        self._started = 0.0
        self._ready_at: float | None = None
        self._cancelled = False
        self.request: RigRequest | None = None
        self.progress: tuple[str, float] = ("", 0.0)

    @property
    def busy(self) -> bool:
        return self.request is not None

    @property
    def cancelling(self) -> bool:
        return self.busy and self._cancelled

    def start(self, request: RigRequest) -> bool:
        """Begin rigging `request.gaussians`; returns False (and does nothing) while a run is in flight."""
        if self.busy:
            return False
        if self._process is None:
            self._spawn()
        self.request, self._cancelled, self._started = request, False, time.perf_counter()
        self.progress = (self._stages[0], 0.0) if self._stages else (LOADING_STAGE, 0.0)
        keep = None if request.keep is None else request.keep.transformed(request.orientation)
        options = rig_options(request.steps, request.seed, request.predictor, keep, request.resample, request.fill)
        self._process.send(("rig", gaussians_arrays(request.gaussians), options))
        return True

    def cancel(self) -> None:
        """Stop the run in flight now: its process is ended (a new one starts for the next run)."""
        if self.busy and not self._cancelled:
            self._cancelled = True
            self._process.kill()

    def poll(self) -> RigDone | None:
        """The finished run, once; None while running or idle."""
        while True:
            try:
                process, message = self._replies.get_nowait()
            except Empty:
                return None
            if process is not self._process:
                continue  # from a process already given up
            done = self._finish(message)
            if done is not None:
                return done

    def shutdown(self) -> None:
        """End the rigging process, without waiting."""
        if self._process is not None:
            self._process.kill()
            self._process = None
        self.request = None

    # ------------------------------------------------------------------ internals
    def _spawn(self) -> None:
        self._stages, self._ready_at = (), None
        self._process = RigProcess(self._load, self._on_reply)

    def _on_reply(self, process: RigProcess, message: tuple) -> None:
        """On the reader thread: follow the run's stages; queue what ends a run."""
        if process is not self._process:
            return
        kind = message[0]
        if kind == "ready":
            self._stages, self._ready_at = tuple(message[1]), time.perf_counter()
            if self.busy:
                self.progress = (self._stages[0], 0.0)
        elif kind == "progress":
            stage, fraction = message[1], message[2]
            after = self._stages.index(stage) + 1 if stage in self._stages else len(self._stages)
            self.progress = (self._stages[after] if after < len(self._stages) else "done", fraction)
        else:
            self._replies.put((process, message))
        self.wake()

    def _finish(self, message: tuple) -> RigDone | None:
        """The main thread's part of a final message: the RigDone it makes, if any."""
        kind, request = message[0], self.request
        seconds = time.perf_counter() - self._started
        if kind == "exited":
            status = self._process.exit_status
            self._process = None
            if request is None:
                return None
            self.request = None
            if self._cancelled:
                self._spawn()  # the next run finds the models loaded
                return RigDone(RigOutcome(request, None, True), None, seconds)
            return RigDone(None, f"the rigging process stopped unexpectedly (exit status {status})", seconds)
        if request is None or self._cancelled:
            return None  # a cancelled run ends when its process has
        self.request = None
        if kind == "failed":
            if not self._stages:  # the models did not load: the next run starts a new process
                self._process.kill()
                self._process = None
            return RigDone(None, str(message[1]), seconds)
        load_seconds = max(0.0, self._ready_at - self._started) if self._ready_at is not None else 0.0
        self._ready_at = None  # counted once
        return RigDone(RigOutcome(request, predicted_rig(message[1], request.gaussians.means), False, load_seconds),
                       None, seconds)


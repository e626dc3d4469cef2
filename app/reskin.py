"""Recompute skin weights after rig edits, in the background and debounced.

The main thread calls `request(gaussians, skeleton, revision)` whenever the skin is stale (every
frame is fine: a revision already requested is ignored) and `poll()` every frame. Work starts
once DEBOUNCE_S passed without a newer request, so a drag reskins once, after it ends. Results
come back with the revision they were made for; a result for an older revision is still handed
over and the caller decides (AppState.apply_skin drops it).

The default skin function is the shipped Rigger's `skin()` (what `drive skin` runs), with the
models shared with rig prediction (app/rigging.py: `load_pretrained`, loaded once) and run on its
`model_thread()` with one torch thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from app.rigging import load_pretrained, model_thread
from app.worker import BackgroundTask
from drive_core.gaussians import Gaussians
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton

DEBOUNCE_S = 0.4


def pretrained_skin(gaussians: Gaussians, skeleton: Skeleton) -> SkinWeights:
    """Skin weights of every Gaussian for `skeleton` (both in the file's frame) by the shipped
    models, with one torch thread (the previous count is restored after)."""
    import torch

    rigger = load_pretrained()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return rigger.skin(gaussians, skeleton)
    finally:
        torch.set_num_threads(threads)


@dataclass(frozen=True)
class ReskinResult:
    """One finished run for `revision`: `skin` (SkinWeights over the requested Gaussians, in
    order), or None with `error` (a message for the user). seconds: time spent skinning."""

    revision: int
    skin: SkinWeights | None
    error: str | None
    seconds: float


class ReskinJob:
    """One skinning run at a time, for the latest request.

    skin_fn: (gaussians, skeleton) -> SkinWeights, raising DriveError for bad input (default
    `pretrained_skin`); any other exception is a bug and is re-raised by `poll`.
    """

    def __init__(self, skin_fn: Callable[[Gaussians, Skeleton], SkinWeights] = pretrained_skin):
        self._skin = skin_fn
        self._task = BackgroundTask("drive-reskin", executor=model_thread())
        self._pending: tuple[Gaussians, Skeleton, int] | None = None
        self._pending_since = 0.0
        self._latest: int | None = None  # the revision last requested
        self._running: int | None = None

    @property
    def busy(self) -> bool:
        """A request waits or runs."""
        return self._pending is not None or self._task.busy

    def request(self, gaussians: Gaussians, skeleton: Skeleton, revision: int, now: float | None = None) -> None:
        """Skin `gaussians` (file frame; their means are the skinned points) for `skeleton` (file
        frame) as of `revision`, replacing a request not started yet. now: time.monotonic() by
        default. A revision equal to the last one requested is ignored."""
        if revision == self._latest:
            return
        self._latest = revision
        self._pending = (gaussians, skeleton, revision)
        self._pending_since = time.monotonic() if now is None else now

    def poll(self, now: float | None = None) -> ReskinResult | None:
        """A finished run's result, once (None while waiting, running or idle); starts the pending
        request when nothing runs and DEBOUNCE_S passed since it came. now: time.monotonic()."""
        now = time.monotonic() if now is None else now
        done = self._task.poll()
        result = None
        if done is not None:
            result = ReskinResult(self._running, done.value, done.error, done.seconds)
            self._running = None
        if self._pending is not None and not self._task.busy and now - self._pending_since >= DEBOUNCE_S:
            gaussians, skeleton, revision = self._pending
            self._pending, self._running = None, revision
            skin = self._skin
            self._task.start(f"reskin {revision}", lambda: skin(gaussians, skeleton))
        return result

    def shutdown(self) -> None:
        """Drop the pending request and a queued run; one already running finishes unseen."""
        self._pending = None
        self._task.shutdown()

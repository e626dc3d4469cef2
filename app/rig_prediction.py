"""The Rig panel's prediction: the sampling steps and seed it uses, Predict / Re-sample / Cancel,
the progress of the run in flight, and taking its result into the document.

The work runs in the rigging process of a RigJob (app/rigging.py); a result predicted for a file
no longer open is discarded, an error or a Cancel keeps the current rig.
"""

from __future__ import annotations

from typing import Callable

from app.document_state import DocumentState
from app.rigging import RigJob
from drive_core.errors import DriveError

DEFAULT_STEPS = 0  # 0: each diffusion model's own default (drive_core.rigging.rigger.DEFAULT_STEPS)
STEPS_RANGE = (0, 50)
RIG_ERROR = "Cannot rig"


class RigPrediction:
    """steps, seed: what the next prediction uses. wake: called from another thread when the
    rigging process reports progress or a result (the studio draws a frame at once)."""

    def __init__(self, document: DocumentState, wake: Callable[[], None] = lambda: None):
        self.document = document
        self.job = RigJob(wake=wake)
        self.steps = DEFAULT_STEPS
        self.seed = 0

    @property
    def busy(self) -> bool:
        return self.job.busy

    @property
    def cancelling(self) -> bool:
        return self.job.cancelling

    @property
    def progress(self) -> tuple[str, float]:
        """(stage, fraction done) of the run in flight."""
        return self.job.progress

    def predict(self) -> None:
        """Rig the shown splats on the worker with the panel's steps and seed (ignored while a
        prediction runs or with no document)."""
        doc, state = self.document, self.document.state
        if state.document is None or self.job.busy:
            return
        request = state.rig_request(self.steps, self.seed)
        if self.job.start(request):
            if not doc.typed_save.strip():
                src = state.document.source
                doc.typed_save = str(src.with_name(src.stem + ".rig.json"))
            state.status = f"Rigging {state.document.source.name} (seed {request.seed})..."

    def resample(self) -> None:
        """Another skeleton from the diffusion models: the next seed, then predict."""
        if self.document.state.document is None or self.job.busy:
            return
        self.seed += 1
        self.predict()

    def cancel(self) -> None:
        self.job.cancel()

    def take_result(self) -> None:
        """Collect a finished prediction (a stale one is discarded, an error keeps the current
        rig); stop a run whose file was closed meanwhile."""
        state = self.document.state
        request = self.job.request
        if request is not None and not state.is_current(request):
            self.job.cancel()
        done = self.job.poll()
        if done is None:
            return
        if done.error is not None:
            state.report_error(f"Rigging failed: {done.error}", RIG_ERROR)
            return
        outcome = done.outcome
        if outcome.cancelled:
            state.status = ("Rigging cancelled" if state.is_current(outcome.request)
                            else "Discarded a rig predicted for a file that is no longer open")
            return
        result = outcome.result
        try:
            accepted = state.accept_predicted_rig(outcome.request, result.rig, result.timings, result.warnings,
                                                  outcome.load_seconds)
        except DriveError as exc:
            state.report_error(f"Rigging failed: {exc}", RIG_ERROR)
            return
        if accepted:
            self.document.rig_replaced()

    def shutdown(self) -> None:
        self.job.shutdown()

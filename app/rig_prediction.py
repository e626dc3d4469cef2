"""The Rig panel's prediction: the sampling steps, seed and secondary predictor it uses, Predict /
Re-sample / Cancel, re-sampling one group of secondary joints around the rest of the rig, the
progress of the run in flight, taking its result into the document, and the density sliders.

The work runs in the rigging process of a RigJob (app/rigging.py); a result predicted for a file
no longer open is discarded, an error or a Cancel keeps the current rig.

Density: a predicted rig comes with its secondary samples (RigInfo.samples, file frame); moving a
density slider decodes them again (drive_core.rigging.decoding.redecode, no model run) and puts
the skeleton in as one undo step (a whole drag of the slider is one step), the skin to be
recomputed in the background. Joints edited by hand since the prediction are kept, across any
number of slider moves: `SecondaryDecodes` remembers every skeleton decoded for the rig, and
redecode compares the rig with the one it came from, in which the joints the samples did not
place (kept by hand, kept by a re-sample) are marked as not decoded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from app.document_state import DocumentState
from app.editing import RigEditor
from app.rig_worker import PREDICTORS
from app.rigging import RigJob
from app.state import RigInfo
from drive_core.errors import DriveError
from drive_core.skeleton import Skeleton

DEFAULT_STEPS = 0  # 0: each diffusion model's own default (drive_core.rigging.rigger.DEFAULT_STEPS)
STEPS_RANGE = (0, 50)
RIG_ERROR = "Cannot rig"
PREDICTOR_LABELS = {"gsdiff": "GSDiff", "regression": "Regression baseline", "shape": "Shape (not humanoid)"}  # PREDICTORS, for the combo
DEFAULT_DENSITY = 0.5  # drive_core.rigging.consensus.DEFAULT_DENSITY: the expected-IoU choice
#: The secondary groups (drive_core.rigging.gsdiff.SECONDARY_GROUPS); the per-group sliders are
#: the first two, the one density slider sets all three.
DENSITY_GROUPS = ("hair", "cloth", "accessory")
GROUP_SLIDERS = DENSITY_GROUPS[:2]
DECODES_KEPT = 64  # decoded skeletons remembered per rig (undo finds the one a skeleton came from)
#: How far a joint the samples did not place is moved in `Decoded.previous`, metres.
NOT_DECODED_OFFSET = 1.0


@dataclass(frozen=True)
class Density:
    """The sliders: `overall` (the one slider) and one value per DENSITY_GROUPS name, in [0, 1]."""

    overall: float = DEFAULT_DENSITY
    groups: tuple[float, ...] = (DEFAULT_DENSITY,) * len(DENSITY_GROUPS)

    def of(self, group: str) -> float:
        return self.groups[DENSITY_GROUPS.index(group)]

    def mapping(self) -> dict[str, float]:
        """{group: density}, what decoding.decode takes."""
        return dict(zip(DENSITY_GROUPS, self.groups))

    def with_value(self, value: float, group: str | None = None) -> "Density":
        """The density with `value` for `group`, or for every group (and `overall`) when None."""
        value = float(np.clip(value, 0.0, 1.0))
        if group is None:
            return Density(value, (value,) * len(DENSITY_GROUPS))
        groups = list(self.groups)
        groups[DENSITY_GROUPS.index(group)] = value
        return Density(self.overall, tuple(groups))


@dataclass(frozen=True)
class Decoded:
    """One skeleton put in from secondary samples: info (the prediction's RigInfo, its samples
    included), the density it was decoded at, the skeleton as put in, and `previous`, that
    skeleton as `redecode` compares against: the joints the samples did not place (kept by hand
    or by a re-sample) moved NOT_DECODED_OFFSET along +Y, so a later re-decoding keeps them again."""

    info: RigInfo
    density: Density
    skeleton: Skeleton
    previous: Skeleton

    @cached_property
    def keys(self) -> set:
        """joint_keys of the skeleton as put in."""
        return joint_keys(self.skeleton)

    @cached_property
    def decoded_keys(self) -> set:
        """joint_keys of `previous`."""
        return joint_keys(self.previous)


def joint_keys(skeleton: Skeleton) -> set:
    """(name, position bytes, group, parent name) of every joint: what redecode compares."""
    return {(n, skeleton.positions[i].tobytes(), skeleton.groups[i],
             None if skeleton.parents[i] < 0 else skeleton.names[skeleton.parents[i]])
            for i, n in enumerate(skeleton.names)}


def not_decoded(skeleton: Skeleton, names) -> Skeleton:
    """`skeleton` with the joints named `names` moved NOT_DECODED_OFFSET along +Y."""
    positions = skeleton.positions.copy()
    for name in names:
        positions[skeleton.index(name), 1] += NOT_DECODED_OFFSET
    return Skeleton(skeleton.names, skeleton.parents, positions, skeleton.groups)


class SecondaryDecodes:
    """The skeletons decoded from secondary samples for the current rig editor, most recent last,
    and re-decoding the rig at another density."""

    def __init__(self):
        self._editor: RigEditor | None = None
        self._decoded: list[Decoded] = []
        self._added = 0  # skeletons remembered so far
        self._match: tuple[tuple, Decoded | None] = ((), None)  # (editor, revision, added), its Decoded

    def start(self, editor: RigEditor, info: RigInfo) -> None:
        """A new predicted rig (`editor`'s current skeleton, made with `info`)."""
        self._editor, self._decoded = editor, []
        self.add(info)

    def add(self, info: RigInfo, density: Density = Density(), hand_kept=(), replace_latest: bool = False) -> None:
        """Remember the editor's current skeleton as decoded from `info.samples` at `density`,
        with the joints named `hand_kept` kept by hand (replace_latest: in place of the latest)."""
        if self._editor is None or info.samples is None:
            return
        skeleton = self._editor.skeleton
        kept = () if info.samples.kept is None else info.samples.kept.names
        off = [n for n in {*kept, *hand_kept} if n in skeleton.names and skeleton.groups[skeleton.index(n)] != "body"]
        if replace_latest and self._decoded:
            self._decoded.pop()
        self._decoded.append(Decoded(info, density, skeleton, not_decoded(skeleton, off)))
        del self._decoded[:-DECODES_KEPT]
        self._added += 1

    def current(self, editor: RigEditor | None, revision: int) -> Decoded | None:
        """The remembered skeleton the editor's current one came from: the one sharing the most
        joints with it (the latest of equals); None without samples for this editor."""
        if editor is None or editor is not self._editor or not self._decoded:
            return None
        key = (id(editor), revision, self._added)
        if self._match[0] != key:
            keys = joint_keys(editor.skeleton)
            scores = [len(keys & d.keys) for d in self._decoded]
            best = len(scores) - 1 - int(np.argmax(scores[::-1]))
            self._match = (key, self._decoded[best])
        return self._match[1]

    def redecode(self, editor: RigEditor, revision: int, density: Density) -> tuple[Skeleton, Decoded, set] | None:
        """(the editor's skeleton decoded again from its samples at `density` with the joints edited
        by hand since kept, the remembered skeleton it came from, the names of the non-body joints
        kept by hand); None without samples."""
        from drive_core.rigging.decoding import redecode

        came_from = self.current(editor, revision)
        if came_from is None:
            return None
        current = editor.skeleton
        skeleton = redecode(current, came_from.previous, came_from.info.samples, density.mapping())
        hand_kept = {n for n, _, g, _ in joint_keys(current) - came_from.decoded_keys if g != "body"}
        return skeleton, came_from, hand_kept

    def is_latest(self, decoded: Decoded) -> bool:
        return bool(self._decoded) and self._decoded[-1] is decoded


class RigPrediction:
    """steps, seed, predictor: what the next prediction uses. density: the sliders' values (they
    follow the skeleton shown: undo brings back the density it was decoded at). wake: called from
    another thread when the rigging process reports progress or a result (the studio draws a frame
    at once). redecode_ms: how long the last density change took (re-decoding and putting the
    skeleton in), or None. density_held: which density slider is held since it last changed the
    rig (its next change merges into that undo step; "" the one for every group), or None."""

    def __init__(self, document: DocumentState, wake: Callable[[], None] = lambda: None):
        self.document = document
        self.job = RigJob(wake=wake)
        self.steps = DEFAULT_STEPS
        self.seed = 0
        self.predictor = PREDICTORS[0]
        self.density = Density()
        self.redecode_ms: float | None = None
        self.density_held: str | None = None
        self.decodes = SecondaryDecodes()
        self._shown: tuple | None = None  # (editor id, rig revision) the sliders were last set for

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
        """Rig the shown splats on the worker with the panel's steps, seed and predictor (ignored
        while a prediction runs or with no document)."""
        doc, state = self.document, self.document.state
        if state.document is None or self.job.busy:
            return
        request = state.rig_request(self.steps, self.seed, self.predictor)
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

    def resample_group(self, group: str) -> None:
        """New `group` joints (DENSITY_GROUPS) around the rest of the rig, which stays exactly as
        it is: the next seed, the rig's skeleton kept (ignored while a prediction runs or without
        a rig)."""
        state = self.document.state
        if state.document is None or state.editor is None or self.job.busy:
            return
        self.seed += 1
        request = state.rig_request(self.steps, self.seed, self.predictor, state.editor.skeleton, (group,))
        if self.job.start(request):
            state.status = f"Re-sampling the {group} of {state.document.source.name} (seed {request.seed})..."

    def resample_chain(self, joint: int) -> None:
        """New joints where the secondary `joint` and its descendants of the same group are (the
        region is re-sampled: every other joint, of every group, stays exactly as it is): the
        next seed (ignored for a body joint, while a prediction runs or without a rig)."""
        state = self.document.state
        if state.document is None or state.editor is None or self.job.busy:
            return
        skeleton = state.editor.skeleton
        group = skeleton.groups[joint]
        if group == "body":
            return
        chain = {joint}
        for j in range(len(skeleton)):  # parents come before children
            if skeleton.parents[j] in chain and skeleton.groups[j] == group:
                chain.add(j)
        keep, _ = skeleton.subset(np.array([j not in chain for j in range(len(skeleton))], dtype=bool))
        self.seed += 1
        request = state.rig_request(self.steps, self.seed, self.predictor, keep, (group,), fill=True, base=skeleton)
        if self.job.start(request):
            state.status = (f"Re-sampling the chain of {skeleton.names[joint]} "
                            f"({len(chain)} joints, seed {request.seed})...")

    def cancel(self) -> None:
        self.job.cancel()

    # ------------------------------------------------------------------ density
    def density_source(self) -> Decoded | None:
        """What the current skeleton was decoded from (None: no samples, e.g. a loaded rig)."""
        state = self.document.state
        return self.decodes.current(state.editor, state.rig_revision)

    def set_density(self, value: float, group: str | None = None, merge: bool = False) -> None:
        """Decode the rig's samples again with `value` for `group` (None: every group) and put the
        skeleton in as one undo step (merge: into the last one, the slider still held)."""
        state = self.document.state
        editor = state.editor
        if editor is None or editor.dragging:
            return
        density = self.density.with_value(value, group)
        start = time.perf_counter()
        try:
            found = self.decodes.redecode(editor, state.rig_revision, density)
        except DriveError as exc:
            state.report_error(f"Re-decoding failed: {exc}", "Cannot change the density")
            return
        if found is None:
            return
        skeleton, came_from, hand_kept = found
        self.density = density
        label = f"{'Secondary' if group is None else group.capitalize()} density"
        self.document.replace_skeleton(skeleton, label, merge=merge)
        self.decodes.add(came_from.info, density, hand_kept, replace_latest=merge and self.decodes.is_latest(came_from))
        self._shown = (id(editor), state.rig_revision)
        self.redecode_ms = (time.perf_counter() - start) * 1000.0
        secondary = sum(g != "body" for g in skeleton.groups)
        state.status = f"{label} {value:.2f}: {secondary} secondary joints (re-decoded in {self.redecode_ms:.0f} ms)"

    def _follow_history(self) -> None:
        """Set the sliders to the density the shown skeleton was decoded at, when it changed."""
        state = self.document.state
        key = (id(state.editor), state.rig_revision)
        if key == self._shown or state.editor is None or state.editor.dragging:
            return
        self._shown = key
        source = self.density_source()
        self.density = Density() if source is None else source.density
        if source is not None and state.rig_info is not source.info:
            state.rig_info = source.info

    # ------------------------------------------------------------------ results
    def take_result(self) -> None:
        """Collect a finished prediction (a stale one is discarded, an error keeps the current
        rig); stop a run whose file was closed meanwhile; set the sliders for the skeleton shown."""
        state = self.document.state
        request = self.job.request
        if request is not None and not state.is_current(request):
            self.job.cancel()
        done = self.job.poll()
        if done is not None:
            self._take(done)
        self._follow_history()

    def _take(self, done) -> None:
        state = self.document.state
        if done.error is not None:
            state.report_error(f"Rigging failed: {done.error}", RIG_ERROR)
            return
        outcome = done.outcome
        if outcome.cancelled:
            state.status = ("Rigging cancelled" if state.is_current(outcome.request)
                            else "Discarded a rig predicted for a file that is no longer open")
            return
        request, result = outcome.request, outcome.result
        try:
            if request.keep is not None:
                if self.document.accept_resampled(request, result, outcome.load_seconds):
                    self.decodes.add(state.rig_info)
                return
            accepted = state.accept_predicted_rig(request, result.rig, result.timings, result.warnings,
                                                  outcome.load_seconds, result.samples)
        except DriveError as exc:
            state.report_error(f"Rigging failed: {exc}", RIG_ERROR)
            return
        if accepted:
            self.decodes.start(state.editor, state.rig_info)
            self.document.rig_replaced()

    def shutdown(self) -> None:
        self.job.shutdown()

"""The end-to-end predictor: Gaussians in any frame -> Rig (skeleton with hair/cloth joints and
top-4 skin weights) in the input's own coordinates.

Pipeline (docs/method.md#pipeline): detect up/facing (or take --up/--facing) -> canonical frame -> render the
four canonical views -> sample opaque means -> encoders -> GSDiff body + GSDiff other joints ->
BoneFlow + MST bones -> names -> learned skinning of every Gaussian (or mesh vertex) -> back to the
file's frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from drive_core.errors import DriveError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights
from drive_core.rigging.checkpoints import load_checkpoint
from drive_core.rigging.consensus import Clusters, sample_clusters
from drive_core.rigging.decoding import Density, SecondarySamples, decode, named_skeleton, ordered_kept
from drive_core.rigging.features import Encoded, Encoders
from drive_core.rigging.gsdiff import SECONDARY_GROUPS, to_canonical as slots_to_canonical
from drive_core.rigging.predictors import (CONSENSUS_MERGE, SURFACE_GAP, OtherRegressionPredictor, predictor_registry,
                                          slots_to_joints)
from drive_core.rigging.knees import knees_to_leg_centre
from drive_core.rigging.neck import head_onto_neck
from drive_core.rigging.precision import sampler_products
from drive_core.rigging.parts import interior_points, segment_vote, surface_neighbours
from drive_core.rigging.refine import PULLED, inside_mask, pull_inside, tested_points
from drive_core.rigging.symmetry import symmetric_body
from drive_core.rigging.tips import hand_tips_to_fingertips
from drive_core.rigging.wrist import wrists_to_narrowest
from drive_core.rigging.inputs import MIN_OPACITY, RigInputs, opaque_sample, view_coordinates
from drive_core.skeleton import BODY_JOINTS, GROUPS, Skeleton
from drive_core.axes import AXES, axes_rotation, axis_vector
from drive_core.metrics import point_segment_distances, skeleton_segments
from drive_core.render.offscreen import render_images, to_uint8
from drive_core.render.views import VIEW_NAMES, canonical_cameras
from drive_core.resources import asset_path
from drive_core.rigging.orientation import CUBE_ROTATIONS, UP_OF_CLASS, detect_orientation
from drive_core.rigging.skinning import distance_skin, skin_points

STAGE_FILES = {"body": "body.pt", "other": "other.pt", "boneflow": "boneflow.pt", "skin": "skin.pt",
               "orientation": "orientation.pt", "parts": "parts.pt"}
#: Stages a models folder may lack: without parts.pt the secondary joints stay where sampled
#: (drive_core.rigging.parts), as in folders trained before the part classifier.
OPTIONAL_STAGES = ("parts",)
#: Opaque means the part classifier labels (a seeded random subset of larger inputs) for moving
#: secondary joints onto their part: denser than the encoders' 1024 points, so a joint lands on
#: the part's surface and not between samples.
PART_POINTS = 32_768
#: The joint predictors `Rigger.from_pretrained(joints=...)` can load: {slot: (file, stage)} in
#: place of STAGE_FILES' body and other models. "regression" is the paper's "w/o diffusion"
#: baseline (docs/results.md compares the two); bones, skinning and orientation are the same
#: models either way.
JOINT_MODELS = {"gsdiff": {},
                "regression": {"body": ("baselines/regression.pt", "regression"),
                               "other": ("baselines/other_regression.pt", "other_regression")}}
#: How kept joints condition the secondary sampler when some groups are re-sampled: None samples
#: the re-sampled groups unconditioned (the kept joints are only used to drop clusters they
#: already cover); "x0" and "replace" inpaint them (drive_core.rigging.diffusion.Known). On the
#: 17 validation characters of data/tpose240 with hair, re-sampled hair scores IoU 0.591
#: unconditioned and 0.465 with "x0" (a fresh full sample: 0.623; "replace" scored below "x0"
#: on 5 of them): the model never saw fixed slots in training, and inpainting pulls its other
#: slots off the hair (docs/method.md#density-kept-joints-and-the-predictor).
INPAINT_MODE: str | None = None
#: Denoising steps of each diffusion model when the caller gives none: the body model's mean of 8
#: samples is most accurate at 4 DDIM steps on the validation split (predictors.BODY_SAMPLES);
#: the secondary model's expected-IoU consensus scores 0.524 secondary IoU at 4 steps against
#: 0.516 at 3 (32 samples, all 200 validation characters; predictors.CONSENSUS_SAMPLES).
DEFAULT_STEPS = {"body": 4, "other": 4}
#: The four views are rendered from at most this many splats (the renderer's level-of-detail
#: subset, drive_core.render.splat_renderer.lod_ranks): the training rows' views are renders of
#: 20,000 splats (drive_core.data.dataset), and at 128 px a larger set changes the image less
#: than its sampling does (100k splats of a synthetic character: 1.0 grey levels of 255 from
#: the full render, against 2.2 for the same character sampled with 20k) for a fifth of the
#: draw time (0.15 s against 0.69 s for the four views). On the real val humanoids the body and
#: skin figures stay the same and all-joint IoU goes from 22.9 to 23.8 (docs/results.md).
VIEW_SPLATS = 20_000
#: Opaque means kept before farthest-point sampling (a seeded random subset of large inputs):
#: sampling cost grows with the pool, and 1024 points spread over 10k cover a body as well.
SAMPLING_POOL = 10_000
#: Opaque means each of the orientation classifier's farthest-point samples is drawn from.
ORIENTATION_POOL = 2_000
#: Pools (seeds 0, 1, ...) whose classifier probabilities are averaged: one sample's farthest
#: points can tip a close front/back call (a real val file was right on 5 of 6 pools of 20,000).
#: The farthest-point loop scales with the pool: four pools of 2,000, sampled in one loop and
#: classified, take 0.05 s at 100k Gaussians against 0.02 s for one pool of 8,000. On the real
#: val humanoids both they and four pools of 8,000 are right under all 24 turns on 16 of 16
#: files, one pool of 8,000 on 15.
ORIENTATION_DRAWS = 4
#: Below this orientation confidence, or with the surface this far (median, canonical units)
#: from the body bones, the input is reported as not looking humanoid (the rig is still made).
MIN_ORIENTATION_CONFIDENCE = 0.5
MAX_BONE_GAP = 0.1
_BODY_NAMES = frozenset(BODY_JOINTS)
#: Rigger's switches for the geometry after learning (keyword arguments and attributes).
GEOMETRY_STEPS = ("pull_inside", "symmetric", "fingertips", "neck", "wrists", "knees")
#: The up axis second in the classifier's probability (summed over its four facings) is checked
#: against the first when it holds at least UP_CHECK_SHARE: the body model is run under the best
#: rotation of each (one sample, `Rigger.body_inside`), and the second wins when a larger share
#: of its core joints lies inside the character, by more than UP_CHECK_MARGIN. The body model
#: always answers an upright humanoid, so under a wrong up its limbs miss the body. Checked on
#: 317 characters (real humanoid train and val rows, 50 super-deformed and 42 posed synthetic
#: val characters): 24 checked, 4 of the 5 wrong ups corrected (inside shares 0.45-0.64
#: against 0.68-0.95; the fifth gave its runner-up 0.008), no right one broken (the closest:
#: the runner-up as good, 0.0 ahead). A check costs two body samples, each with its own views,
#: about 1.1 s at 100k; the rig (seed 0) and `skin` then reuse the chosen rotation's views and
#: sampling (0.2-0.3 s). The runner-up is not run when the first already has 1 - UP_CHECK_MARGIN
#: of its joints inside (it could not win), which halves the check on most upright characters.
UP_CHECK_SHARE = 0.05
UP_CHECK_MARGIN = 0.1
#: When the up check's best reading has fewer than BODY_CENTRE_INSIDE of its core joints inside and
#: the splats' median lies more than BODY_CENTRE_SHIFT of the height from their bounds' centre (a
#: long prop: a staff held forward stretches the bounds past the body, and the body model, which
#: expects the body at the centre, draws it beside the splats), the check is run again in the frame
#: centred on the median (Gaussians.canonical_frame) and that frame is taken when more joints fall
#: inside there, by UP_CHECK_MARGIN. A character that far off centre is checked even when the
#: classifier leaves no doubt or the axes are given (one body draw, which the rig reuses). No real
#: val or development humanoid lies that far off centre (all below 0.05), so none is framed anew.
BODY_CENTRE_INSIDE = 0.5
BODY_CENTRE_SHIFT = 0.05


def default_model_dir() -> Path:
    return asset_path("models")


@dataclass
class RigResult:
    """rig: in the input's coordinates. warnings: one line each. timings: seconds per stage.
    rotation: (3, 3) the input axes -> +Y up / +Z facing used. orientation_confidence: in [0, 1]
    (1 when given by the caller)."""

    rig: Rig
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    orientation_confidence: float = 1.0
    #: The secondary samples behind the rig, decoding into the input's coordinates:
    #: `decoding.decode(result.samples, density)` gives the skeleton at another density.
    samples: SecondarySamples | None = None


#: The stages of `Rigger.rig`, in order, as reported to a progress callback.
STAGES = ("orientation", "views", "sampling", "encoders", "body joints", "other joints", "bones", "skinning")


class RigCancelled(DriveError):
    """The caller's progress callback asked to stop."""


class _Clock:
    """Times the stages; after each one, calls progress(stage, fraction done) and stops the run
    (RigCancelled) when it returns False."""

    def __init__(self, progress: Callable[[str, float], bool | None] | None = None):
        self.timings: dict[str, float] = {}
        self.progress = progress
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._t
        self._t = now
        if self.progress is not None and self.progress(name, (STAGES.index(name) + 1) / len(STAGES)) is False:
            raise RigCancelled(f"rigging cancelled after {name}")


def _encoder_state(state: dict) -> dict:
    return {k[len("encoders."):]: v for k, v in state.items() if k.startswith("encoders.")}


def _load_stage(stages: dict, path: Path, name: str, known_encoders: list):
    """(stage, model in eval mode, checkpoint payload). A stage trained on frozen encoders gets
    them from its own file; encoders equal to ones already loaded (`known_encoders`: (state,
    Encoders) pairs, extended here) are shared, so they run once per character."""

    payload = load_checkpoint(path, name)
    stage = stages[name]
    model_config = payload["config"].get("model", {})
    enc_state = _encoder_state(payload["state"])
    if getattr(stage, "needs_encoder", False):
        encoders = next((e for state, e in known_encoders if state.keys() == enc_state.keys()
                         and all(torch.equal(state[k], enc_state[k]) for k in state)), None)
        if encoders is None:
            encoders = Encoders()
            encoders.load_state_dict(enc_state)
            known_encoders.append((enc_state, encoders))
        model = stage.build(model_config, encoders)
        head_state = {k: v for k, v in payload["state"].items() if not k.startswith("encoders.")}
        missing, unexpected = model.load_state_dict(head_state, strict=False)
        if unexpected or any(not k.startswith("encoders.") for k in missing):
            raise DriveValueError(f"{path}: weights do not fit the {name} model")
    else:
        model = stage.build(model_config)
        model.load_state_dict(payload["state"])
        if enc_state:
            known_encoders.append((enc_state, model.encoders))
    model.eval()
    return stage, model, payload


class Encodings:
    """Each stage's encoder output for one character; stages sharing encoders share one run.
    `enc[stage]` -> Encoded."""

    def __init__(self, models: dict, tensors: tuple):
        self._models, self._tensors, self._done = models, tensors, {}

    def __getitem__(self, stage: str) -> Encoded:
        encoders = self._models[stage].encoders
        if id(encoders) not in self._done:
            with torch.no_grad():
                self._done[id(encoders)] = encoders(*self._tensors)
        return self._done[id(encoders)]


@dataclass(frozen=True)
class _BodyDraw:
    """What the up check computed under one rotation, for the rig to reuse: the canonical
    Gaussians, their seed-0 inputs and encodings, the body joints (25, 3) of seed 0 at the default
    steps (symmetric, not pulled inside), and the generator's state after that draw (the
    secondary joints are drawn next). inside: (len(PULLED),) bool, which of the joints the pull
    moves (refine.PULLED) lie inside the character. to_canonical: (4, 4) the file -> canonical
    transform of that frame."""

    canonical: Gaussians
    inputs: RigInputs
    enc: Encodings
    body: np.ndarray
    generator_state: torch.Tensor
    inside: np.ndarray
    to_canonical: np.ndarray


class Rigger:
    """Holds the trained stages. `Rigger.from_pretrained()` loads the shipped ones."""

    def __init__(self, stages: dict, models: dict, cards: dict, pull_inside: bool = True, symmetric: bool = True,
                 fingertips: bool = True, neck: bool = True, wrists: bool = True, knees: bool = True):
        """pull_inside: move body joints that land outside the character into it (`rig`);
        symmetric: make nearly mirrored left/right body joints mirror exactly (symmetry.py);
        fingertips: move the hand tips to the ends of the hands' Gaussians (tips.py);
        neck: lower a head joint that lies above the character's neck onto it (neck.py);
        wrists: slide the wrists (and elbows) along the arms to their narrowest slice (wrist.py);
        knees: centre the knees across their legs' slices (knees.py)."""
        self.stages, self.models, self.cards = stages, models, cards
        self.pull_inside, self.symmetric, self.fingertips = pull_inside, symmetric, fingertips
        self.neck, self.wrists, self.knees = neck, wrists, knees

    def geometry(self, exclude: tuple[str, ...] = ()) -> dict[str, bool]:
        """Which steps after learning are on, by their keyword argument names (GEOMETRY_STEPS),
        less `exclude`."""
        return {name: getattr(self, name) for name in GEOMETRY_STEPS if name not in exclude}

    @classmethod
    def from_pretrained(cls, directory: str | Path | None = None, threads: int | None = None,
                        joints: str = "gsdiff", pull_inside: bool = True, secondary: str | None = None,
                        symmetric: bool = True, fingertips: bool = True, neck: bool = True,
                        wrists: bool = True, knees: bool = True) -> "Rigger":
        """Load the models in `directory` (default: the shipped ones); `joints` picks the joint
        predictors (JOINT_MODELS: "gsdiff" or "regression"), `secondary` the secondary-joint one
        alone (default: as `joints`); pull_inside, symmetric, fingertips, neck, wrists, knees: see
        Rigger."""
        for choice in (joints, secondary or joints):
            if choice not in JOINT_MODELS:
                raise DriveValueError(f"unknown joint predictor {choice!r}: use one of {', '.join(JOINT_MODELS)}")
        if threads:
            torch.set_num_threads(threads)
        directory = Path(directory) if directory else default_model_dir()
        registry = predictor_registry()
        stages, models, cards, known = {}, {}, {}, []
        for name in ("body", "other", "boneflow", "skin", "orientation", "parts"):
            chosen = (secondary or joints) if name == "other" else joints
            file, stage = JOINT_MODELS[chosen].get(name, (STAGE_FILES[name], name))
            path = directory / file
            if not path.exists() and name in OPTIONAL_STAGES:
                continue
            if not path.exists():
                raise DriveValueError(f"{path}: missing model file (train it with `drive train --stage {stage}`)")
            stages[name], models[name], payload = _load_stage(registry, path, stage, known)
            cards[name] = payload.get("metrics", {})
        return cls(stages, models, cards, pull_inside, symmetric, fingertips, neck, wrists, knees)

    # -- frames ---------------------------------------------------------------------------------

    def orientation(self, g: Gaussians, up: str | None, facing: str | None) -> tuple[np.ndarray, float]:
        """(3, 3) rotation taking the file's axes to +Y up / +Z facing, and its confidence."""
        return self._reading(g, up, facing)[:2]

    def _oriented(self, g: Gaussians, up: str | None,
                  facing: str | None) -> tuple[np.ndarray, float, _BodyDraw | None, np.ndarray]:
        """`orientation`, the body draw under the chosen rotation when one was made (the up
        check, `_checked_up`, or the frame of a character off centre, `_framed_choice`), else
        None, and the file -> canonical (4, 4) transform: the draw's, else the bounds' frame."""
        rot, conf, drawn = self._reading(g, up, facing)
        return rot, conf, drawn, (self._to_canonical(g, rot) if drawn is None else drawn.to_canonical)

    def _reading(self, g: Gaussians, up: str | None,
                 facing: str | None) -> tuple[np.ndarray, float, _BodyDraw | None]:
        """`_oriented`'s rotation, confidence and draw."""
        if up is not None and facing is not None:
            rot = axes_rotation(up, facing)
            return rot, 1.0, self._framed_choice(g, [rot], check_up=False)[1]
        # (ORIENTATION_DRAWS, n): equal sizes, n = min(pool, opaque count)
        pools = np.stack([_opaque_pool(g, ORIENTATION_POOL, seed) for seed in range(ORIENTATION_DRAWS)])
        rot, conf, probs = detect_orientation(self.models["orientation"], g.means[pools], g.base_colors[pools])
        if up is None and facing is None:
            return self._checked_up(g, probs)
        if up is not None:  # keep the detected facing among those perpendicular to the given up
            rot = axes_rotation(up, _closest_axis(rot.T @ np.array([0.0, 0.0, 1.0]), up))
        else:
            rot = axes_rotation(_closest_axis(rot.T @ np.array([0.0, 1.0, 0.0]), facing), facing)
        return rot, float(conf), self._framed_choice(g, [rot], check_up=False)[1]

    def _checked_up(self, g: Gaussians, probs: np.ndarray) -> tuple[np.ndarray, float, _BodyDraw | None]:
        """The classifier's rotation (3, 3) and probability, from its probabilities (24,) over
        CUBE_ROTATIONS, or the best rotation under the runner-up up axis where the body model
        fits the character clearly better there (UP_CHECK_SHARE, UP_CHECK_MARGIN); with the
        chosen rotation's draw when one was made (None when not; see `_framed_choice`)."""
        top = int(np.argmax(probs))
        share = np.bincount(UP_OF_CLASS, probs, minlength=6)
        share[UP_OF_CLASS[top]] = -1.0
        second = int(np.argmax(share))
        classes = [top]
        if share[second] >= UP_CHECK_SHARE:
            classes.append(int(np.argmax(np.where(UP_OF_CLASS == second, probs, -1.0))))
        chosen, drawn = self._framed_choice(g, [CUBE_ROTATIONS[k].T for k in classes], check_up=len(classes) > 1)
        return CUBE_ROTATIONS[classes[chosen]].T.copy(), float(probs[classes[chosen]]), drawn

    def _framed_choice(self, g: Gaussians, rotations: list[np.ndarray],
                       check_up: bool) -> tuple[int, _BodyDraw | None]:
        """The reading taken of `rotations` (3, 3 each: the first, then a runner-up) as (its
        index, its body draw or None). With `check_up`, the body model is drawn under each
        (`_better_up`). A character whose median lies off its bounds' centre (BODY_CENTRE_SHIFT)
        is drawn under the first even without, and when fewer than BODY_CENTRE_INSIDE of the
        joints of the reading fall inside, all are drawn again in the frame centred on the median,
        which is taken when more fall inside there (by UP_CHECK_MARGIN); the draw carries its
        frame."""
        off_centre = _turned_means(g, rotations[0]).centre_shift() > BODY_CENTRE_SHIFT
        if not (check_up or off_centre):
            return 0, None
        chosen, inside, drawn = self._better_up(g, rotations, "bounds")
        if off_centre and inside < BODY_CENTRE_INSIDE:
            again, again_inside, again_drawn = self._better_up(g, rotations, "median")
            if again_inside > inside + UP_CHECK_MARGIN:
                chosen, drawn = again, again_drawn
        return chosen, drawn

    def _better_up(self, g: Gaussians, rotations: list[np.ndarray], centre: str) -> tuple[int, float, _BodyDraw]:
        """Of `rotations` (the first, then an optional runner-up), the one under which more of the
        body model's core joints lie inside g (the runner-up by more than UP_CHECK_MARGIN), in
        frames with `centre` (Gaussians.canonical_frame): (its index, its inside share, its draw)."""
        inside, drawn = self._body_inside(g, rotations[0], centre)
        # a share is at most 1: from 1 - UP_CHECK_MARGIN on, the runner-up cannot win
        if len(rotations) > 1 and inside + UP_CHECK_MARGIN < 1.0:
            other_inside, other_drawn = self._body_inside(g, rotations[1], centre)
            if other_inside > inside + UP_CHECK_MARGIN:
                return 1, other_inside, other_drawn
        return 0, inside, drawn

    def body_inside(self, g: Gaussians, rotation: np.ndarray) -> float:
        """Share of the body model's core joints (one sample, seed 0) inside g (refine.inside_mask)
        when g is turned by `rotation` (3, 3, file axes -> +Y up / +Z facing)."""
        return self._body_inside(g, rotation)[0]

    @torch.no_grad()
    def _body_inside(self, g: Gaussians, rotation: np.ndarray, centre: str = "bounds") -> tuple[float, _BodyDraw]:
        """`body_inside` in the frame with `centre` (Gaussians.canonical_frame), and the draw it made."""
        to_canonical = self._to_canonical(g, rotation, centre)
        gc = g.transformed(to_canonical)
        inputs = self._canonical_inputs(gc, _Clock(), 0)
        enc, gen = self.encodings(inputs), torch.Generator().manual_seed(0)
        body = self._predict_body(enc, DEFAULT_STEPS["body"], gen)
        inside = inside_mask(body[PULLED], tested_points(gc.means[gc.opacities >= MIN_OPACITY]), 1.0)
        return float(inside.mean()), _BodyDraw(gc, inputs, enc, body, gen.get_state(), inside, to_canonical)

    def _predict_body(self, enc: Encodings, steps: int, gen: torch.Generator) -> np.ndarray:
        """(25, 3) float32 canonical body joints of the body model, made symmetric where nearly
        so (with `self.symmetric`; no pull)."""
        encoded = enc["body"]  # the encoders run (once, lazily) in float32, outside the samplers' format
        with sampler_products():
            body = self.stages["body"].predict(self.models["body"], encoded, steps, gen)[0]
        body = body.float().numpy()
        return symmetric_body(body) if self.symmetric else body

    # -- prediction -----------------------------------------------------------------------------

    def _canonical_inputs(self, g: Gaussians, clock: _Clock, seed: int) -> RigInputs:
        cams = canonical_cameras(128, 128)
        # the CPU sort orders equal depth keys by splat index: the views (and the rig) come out the
        # same on every run, which the GPU sort's thread-ordered ties do not guarantee
        views = np.stack([to_uint8(im) for im in render_images(g, [cams[n] for n in VIEW_NAMES], sort="cpu",
                                                               budget=VIEW_SPLATS)])
        clock.lap("views")
        opaque = _opaque_pool(g, SAMPLING_POOL, seed)
        index = opaque_sample(g.subset(opaque))
        inputs = RigInputs.from_gaussians(g, views, opaque[index])
        clock.lap("sampling")
        return inputs

    def encodings(self, inputs: RigInputs) -> Encodings:
        """The stages' encoder outputs for one character's inputs (computed on first use)."""
        return Encodings(self.models, inputs.tensors())

    @torch.no_grad()
    def predict_canonical(self, inputs: RigInputs, steps: int | None = None, seed: int = 0,
                          clock: _Clock | None = None, canonical: Gaussians | None = None,
                          density: Density = None) -> tuple[Skeleton, Encodings]:
        """Joints, bones and names in the canonical frame, and the encodings (for skinning).
        canonical: the character in the canonical frame (see `sample`; without it the sampled
        points stand for it). density: see drive_core.rigging.decoding.decode."""
        samples, enc = self.sample(inputs, steps, seed, clock, canonical)
        skeleton = decode(samples, density)
        if clock is not None:
            clock.lap("bones")
        return skeleton, enc

    @torch.no_grad()
    def sample(self, inputs: RigInputs, steps: int | None = None, seed: int = 0, clock: _Clock | None = None,
               canonical: Gaussians | None = None, kept: Skeleton | None = None,
               resample: tuple[str, ...] = SECONDARY_GROUPS,
               drawn: _BodyDraw | None = None) -> tuple[SecondarySamples, Encodings]:
        """The body joints and the secondary samples of one character (canonical frame), and the
        encodings. canonical: the character in the canonical frame: with `self.pull_inside` body
        joints outside its opaque Gaussians are pulled into them (drive_core.rigging.refine), with
        `self.neck` a head joint above the neck is lowered onto it (drive_core.rigging.neck), with
        `self.fingertips` the hand tips go to the ends of the hands (drive_core.rigging.tips), with
        `self.wrists` the wrists and elbows slide along the arms to the wrists' narrowest slice
        (drive_core.rigging.wrist), with `self.knees` the knees are centred across their legs
        (drive_core.rigging.knees), and
        the part classifier labels PART_POINTS of them (without it, the sampled points).
        kept: joints to keep (canonical; all 25 body joints and any secondary ones):
        the body is not sampled, only clusters of the `resample` groups become new joints (the
        secondary sampler is given the kept secondary joints only when INPAINT_MODE is set).
        drawn: the up check's draw of these inputs (seed 0, default body steps), whose encodings
        and body joints are reused: the same answer as drawing them again."""
        clock = clock or _Clock()
        enc = self.encodings(inputs) if drawn is None else drawn.enc
        gen = torch.Generator().manual_seed(seed)
        for stage in ("body", "other", "boneflow", "skin"):
            enc[stage]
        clock.lap("encoders")
        if kept is None:
            if drawn is None:
                body = self._predict_body(enc, steps or DEFAULT_STEPS["body"], gen)
            else:
                body = drawn.body
                gen.set_state(drawn.generator_state)
            opaque = None if canonical is None else canonical.means[canonical.opacities >= MIN_OPACITY]
            # a draw whose joints the up check found all inside has nothing to pull (the same test)
            if opaque is not None and self.pull_inside and not (drawn is not None and drawn.inside.all()):
                body = pull_inside(body, opaque).astype(np.float32)
            if opaque is not None and self.neck:
                body = head_onto_neck(body, opaque)
            if opaque is not None and self.fingertips:
                body = hand_tips_to_fingertips(body, opaque)
            if opaque is not None and self.wrists:
                body = wrists_to_narrowest(body, opaque)
            if opaque is not None and self.knees:
                body = knees_to_leg_centre(body, opaque)
        else:
            body = np.zeros((len(BODY_JOINTS), 3), np.float32)  # replaced by the kept ones below
        clock.lap("body joints")
        fixed = (None if kept is None or INPAINT_MODE is None
                 else kept.positions[np.array([g != "body" for g in kept.groups], bool)])
        slots, slot_groups, clusters = self._secondary(enc["other"], steps or DEFAULT_STEPS["other"], gen, fixed)
        clock.lap("other joints")
        flow = self.stages["boneflow"].predict_flow(self.models["boneflow"], enc["boneflow"])[0].numpy()
        part_points, part_labels, part_interior = self._parts(enc, inputs, canonical)
        samples = SecondarySamples(slots, slot_groups, clusters, body, inputs.points, flow, np.eye(4),
                                   part_points=part_points, part_labels=part_labels, part_interior=part_interior)
        return (samples if kept is None else samples.with_kept(kept, resample)), enc

    def _parts(self, enc: Encodings, inputs: RigInputs,
               canonical: Gaussians | None) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """(points (Q, 3), labels (Q,) into GROUPS, interior (Q,) bool): PART_POINTS of the opaque
        Gaussians of `canonical` (a seeded random subset; without it the sampled points),
        labelled by the part classifier and voted within colour segments, and which of them lie
        inside their part (drive_core.rigging.parts); three Nones without a part classifier."""
        if "parts" not in self.models:
            return None, None, None
        if canonical is None:
            means, colors = inputs.points, inputs.colors
        else:
            pick = _opaque_pool(canonical, PART_POINTS, 0)
            means, colors = canonical.means[pick], canonical.subset(pick).base_colors
        points = np.ascontiguousarray(means, dtype=np.float32)
        uv = torch.from_numpy(view_coordinates(points))
        labels = self.stages["parts"].predict_labels(self.models["parts"], enc["parts"], torch.from_numpy(points), uv)
        near = surface_neighbours(points)
        voted = segment_vote(near, np.asarray(colors, np.float32), labels.numpy())
        return points, voted, interior_points(near, voted)

    def _secondary(self, enc: Encoded, steps: int, gen: torch.Generator,
                   fixed: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, Clusters]:
        """(slots (R, S, 4), slot groups (R, S), Clusters of the free slots) of the secondary
        predictor; fixed: (F, 3) canonical kept secondary joints given to GSDiff's sampler. The
        regression baseline's one pass is one sample whose merged joints all have p = 1."""
        stage, model = self.stages["other"], self.models["other"]
        if isinstance(stage, OtherRegressionPredictor):
            x, logits = model.head(enc)
            pos, grp = slots_to_joints(x, logits.argmax(-1), enc.points, stage.min_support)[0]
            centres = pos.numpy().astype(np.float64)
            clusters = Clusters(centres, np.ones(len(centres)), grp.numpy().astype(np.int64),
                                np.ones(len(centres), dtype=bool))
            return x[0].numpy()[None], logits[0].argmax(-1).numpy()[None], clusters
        fixed_t = None if fixed is None or len(fixed) == 0 else torch.from_numpy(np.asarray(fixed, np.float32))
        with sampler_products():
            x, groups = stage.sample(model, enc, steps, gen, fixed_t, INPAINT_MODE)
        x, groups = x[0].float(), groups[0]
        free = x[..., 3] > 0
        if fixed_t is not None:
            free[:, :len(fixed_t)] = False
        clusters = sample_clusters(slots_to_canonical(x[..., :3]).numpy(), groups.numpy(), free.numpy(),
                                   enc.points[0].numpy(), CONSENSUS_MERGE, SURFACE_GAP, len(SECONDARY_GROUPS))
        return x.numpy(), groups.numpy().astype(np.int64), clusters

    @torch.no_grad()
    def connect_joints(self, body: np.ndarray, secondary: np.ndarray, secondary_groups: np.ndarray,
                       inputs: RigInputs, enc: Encodings) -> Skeleton:
        """Canonical body joints (25, 3) and secondary joints (K, 3) with group indices (K,) into
        SECONDARY_GROUPS -> the named skeleton, bones by BoneFlow + MST, in topological order."""
        flow = self.stages["boneflow"].predict_flow(self.models["boneflow"], enc["boneflow"])[0].numpy()
        return named_skeleton(body, secondary, secondary_groups, inputs.points, flow)

    @torch.no_grad()
    def skin_canonical(self, enc: Encodings, skeleton: Skeleton, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SkinNet's top-4 rows (joint_index (N, 4), joint_weight (N, 4)) for canonical points (N, 3)."""

        uv = view_coordinates(points)
        groups = np.array([GROUPS.index(g) for g in skeleton.groups])
        return skin_points(self.models["skin"].head, enc["skin"], torch.from_numpy(skeleton.positions.astype(np.float32)),
                           torch.from_numpy(skeleton.parents.astype(np.int64)), torch.from_numpy(groups),
                           torch.from_numpy(points.astype(np.float32)), torch.from_numpy(uv))

    def canonical_transform(self, g: Gaussians, up, facing) -> tuple[np.ndarray, np.ndarray, float]:
        """(file -> canonical (4, 4), rotation (3, 3), confidence): the frame `rig` and `skin` use."""
        rot, conf, _, to_canonical = self._oriented(g, up, facing)
        return to_canonical, rot, conf

    @staticmethod
    def _to_canonical(g: Gaussians, rotation: np.ndarray, centre: str = "bounds") -> np.ndarray:
        """(4, 4) file -> canonical frame (centred on `centre`, Gaussians.canonical_frame) of g
        turned by `rotation` (3, 3)."""
        return _turned_means(g, rotation).canonical_frame(centre=centre).matrix @ _rotation4(rotation)

    def rig(self, g: Gaussians, skin_points: np.ndarray | None = None, steps: int | None = None, seed: int = 0,
            up: str | None = None, facing: str | None = None, source: str = "",
            progress: Callable[[str, float], bool | None] | None = None, density: Density = None,
            keep: Skeleton | None = None, resample: tuple[str, ...] = SECONDARY_GROUPS,
            fill: bool = False) -> RigResult:
        """Rig `g` (file coordinates). skin_points: (M, 3) elements to skin in file coordinates
        (default: g.means; mesh vertices for a mesh input). progress(stage, fraction) is called
        after each of STAGES; returning False cancels (RigCancelled). steps: denoising steps of
        both diffusion models (None: DEFAULT_STEPS). Another seed samples another skeleton.
        density: how many secondary joints (drive_core.rigging.decoding.decode; None: the
        expected-IoU choice). keep: joints to keep exactly (file coordinates; all 25 body joints
        and any secondary ones); the secondary joints of the `resample` groups are sampled anew
        (fill: keep KEEP's joints of those groups too and add new ones only where none is kept,
        which re-samples a region: pass KEEP without the joints to redo)
        around them."""
        _check_input(g)
        if keep is not None:
            keep = _kept_joints(keep, resample, fill)
        clock = _Clock(progress)
        rot, conf, checked, to_canonical = self._oriented(g, up, facing)
        clock.lap("orientation")
        drawn = None
        if checked is not None and seed == 0:  # the up check rendered and sampled this frame already
            gc, inputs = checked.canonical, checked.inputs
            if steps in (None, DEFAULT_STEPS["body"]):
                drawn = checked
            clock.lap("views")
            clock.lap("sampling")
        else:
            gc = g.transformed(to_canonical)
            inputs = self._canonical_inputs(gc, clock, seed)
        to_file = np.linalg.inv(to_canonical)
        kept_c = None if keep is None else keep.transformed(to_canonical)
        samples, enc = self.sample(inputs, steps, seed, clock, gc, kept_c, resample, drawn)
        samples = samples.in_frame(to_file)
        if keep is not None:
            samples = replace(samples, kept=ordered_kept(keep))  # the caller's exact positions, no round trip
        skeleton = decode(samples, density)
        clock.lap("bones")
        pts = g.means if skin_points is None else np.asarray(skin_points, dtype=np.float32)
        skeleton_c = skeleton.transformed(to_canonical)
        index, weight = self.skin_canonical(enc, skeleton_c, _apply(to_canonical, pts))
        clock.lap("skinning")
        warnings = _humanoid_warnings(skeleton_c, inputs.points, conf)
        rig = Rig(skeleton, SkinWeights(pts.astype(np.float32), index, weight), source=source)
        return RigResult(rig, warnings, clock.timings, rot, conf, samples)

    def skin(self, g: Gaussians, skeleton: Skeleton, skin_points: np.ndarray | None = None,
             up: str | None = None, facing: str | None = None) -> SkinWeights:
        """Skin weights only, for a given skeleton in g's coordinates (its joint order kept)."""
        _check_input(g)
        if len(skeleton) == 0:
            raise DriveValueError("the skeleton has no joints")
        _, _, checked, to_canonical = self._oriented(g, up, facing)
        pts = g.means if skin_points is None else np.asarray(skin_points, dtype=np.float32)
        skeleton_c, pts_c = skeleton.transformed(to_canonical), _apply(to_canonical, pts)
        if _BODY_NAMES.intersection(skeleton.names):
            enc = (checked.enc if checked is not None
                   else self.encodings(self._canonical_inputs(g.transformed(to_canonical), _Clock(), 0)))
            index, weight = self.skin_canonical(enc, skeleton_c, pts_c)
        else:
            # a skeleton naming no humanoid body joint (an animal's, a fish's), which SkinNet never
            # saw: S_init's distance weights (on the three such real val files S_init's L1 is
            # 0.61 against 0.87 for SkinNet), and no views or encoders needed
            index, weight = distance_skin(torch.from_numpy(pts_c), torch.from_numpy(skeleton_c.positions.astype(np.float32)),
                                          torch.from_numpy(skeleton_c.parents.astype(np.int64)))
        return SkinWeights(pts.astype(np.float32), index, weight)


def _rotation4(rotation: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous form of a rotation (3, 3)."""
    r4 = np.eye(4)
    r4[:3, :3] = rotation
    return r4


def _turned_means(g: Gaussians, rotation: np.ndarray) -> Gaussians:
    """g with its means turned by `rotation` (3, 3): what the canonical frame is measured on (its
    bounds and median depend on the means and opacities only, so the SH are not turned)."""
    return g.replace(means=_apply(_rotation4(rotation), g.means))


def _kept_joints(keep: Skeleton, resample: tuple[str, ...], fill: bool = False) -> Skeleton:
    """The joints of `keep` outside the `resample` groups, or all of them with `fill` (children of
    a dropped joint re-attach to its nearest kept ancestor); every body joint must be there."""
    unknown = sorted(set(resample) - set(SECONDARY_GROUPS))
    if unknown:
        raise DriveValueError(f"cannot re-sample group {unknown[0]!r}: use {', '.join(SECONDARY_GROUPS)}")
    missing = [n for n in BODY_JOINTS if n not in keep.names]
    if missing:
        raise DriveValueError(f"the kept rig lacks body joint {missing[0]} (keep a rig made by drive rig)")
    if fill:
        return keep
    kept, _ = keep.subset(np.array([g not in resample for g in keep.groups], dtype=bool))
    return kept


def _opaque_pool(g: Gaussians, size: int, seed: int) -> np.ndarray:
    """Indices of g's opaque Gaussians (all if none are), a seeded random `size` of them at most."""
    opaque = np.flatnonzero(g.opacities >= MIN_OPACITY)
    if len(opaque) == 0:
        opaque = np.arange(len(g))
    if len(opaque) > size:
        opaque = np.sort(np.random.default_rng(seed).choice(opaque, size, replace=False))
    return opaque


def _apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (np.asarray(points, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]).astype(np.float32)


def _check_input(g: Gaussians) -> None:
    if len(g) < 16:
        raise DriveValueError(f"cannot rig {len(g)} Gaussians: too few points")
    if not np.isfinite(g.means).all():
        raise DriveValueError("the Gaussians' positions contain NaN or infinite values")


def _humanoid_warnings(skeleton: Skeleton, points: np.ndarray, confidence: float) -> list[str]:
    """Warnings for inputs unlike the characters the models know: an unsure orientation, or a
    surface that is not wrapped around the predicted body bones (on a humanoid almost every
    surface point is within MAX_BONE_GAP of a bone; limbs and torso are thin)."""

    out = []
    if confidence < MIN_ORIENTATION_CONFIDENCE:
        out.append(f"the shape does not look like a standing humanoid (orientation confidence {confidence:.2f}); "
                   "the rig is a best guess: check it, or pass --up and --facing")
    body, _ = skeleton.subset(skeleton.group_mask("body"))
    starts, ends = skeleton_segments(body)
    gap = float(np.median(point_segment_distances(points, starts, ends).min(axis=1))) if len(starts) else np.inf
    if gap > MAX_BONE_GAP:
        out.append(f"the surface lies far from the predicted body bones (median {gap:.3f} of the height): "
                   "the input may not be humanoid; the rig is a best guess (for an animal or another shape that is "
                   "not humanoid, --joints shape or the studio's Shape predictor builds joints along the shape)")
    return out


def _closest_axis(detected: np.ndarray, perpendicular_to: str) -> str:
    """The axis name nearest the detected direction (3,) (file axes) among those perpendicular
    to the given axis: keeps the detected facing under a given up, or the detected up under a
    given facing."""

    given = axis_vector(perpendicular_to)
    return max((a for a in AXES if abs(np.dot(AXES[a], given)) < 0.5),
               key=lambda a: float(np.dot(AXES[a], detected)))

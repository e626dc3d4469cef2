"""The rigging process: the studio's Predict runs `Rigger.rig` in a child process of its own
(`python -m app.rig_worker`), so the model's threads never wait for the UI's interpreter lock,
use every core while the UI sleeps, and a Cancel ends the run at once by ending the process.

The child loads the models once at start and then rigs one request after another until its
stdin closes. Messages are pickled tuples of plain values and numpy arrays, exchanged between
the studio and its own child only (no user file is ever unpickled): requests on the child's
stdin, replies on a private copy of its stdout (stdout itself is pointed at stderr, so a
library's print cannot break the stream).

Requests:
    ("rig", gaussians, options)          gaussians: `gaussians_arrays`; options: Rigger.rig keywords,
                                         "keep" as `skeleton_arrays`, and "predictor" (PREDICTORS)
Replies, in order:
    ("ready", stages)                    the default predictor is loaded; stages: the rigger's STAGES
    ("progress", stage, fraction)        after each stage of a run
    ("rigged", rig)                      a run's result: `rig_arrays`, its secondary samples included
    ("failed", message)                  a run's error, or the models' (the child exits when the
                                         default predictor's models fail to load)

The child keeps one rigger per predictor asked for: the default one loaded at start, another one
the first time a request names it.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pickle
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, BinaryIO, Callable

import numpy as np

from drive_core.errors import DriveError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights
from drive_core.skeleton import Skeleton

if TYPE_CHECKING:
    from drive_core.rigging.decoding import SecondarySamples

OUT_OF_MEMORY = "out of memory while rigging (close other programs or rig fewer splats)"
#: The child runs at this scheduling niceness (Unix): the UI, which sleeps between its few frames
#: while a rig is predicted, gets a core at once when it draws one, and the child every cycle the
#: UI leaves.
WORKER_NICENESS = 10
#: The predictors, the default first: the secondary-joint models (Rigger.from_pretrained(secondary=...))
#: and "shape", every joint along the shape of a character that is not humanoid (ShapeRigger).
PREDICTORS = ("gsdiff", "regression", "shape")


@dataclass(frozen=True)
class PredictedRig:
    """A run's result back in the studio: rig (skinning the requested Gaussians' means, in
    order), seconds per stage, the rigger's warnings, and the secondary samples behind the rig
    (decoding into the rig's frame; None from a rigger that keeps none)."""

    rig: Rig
    timings: dict[str, float]
    warnings: tuple[str, ...]
    samples: SecondarySamples | None = None


def worker_threads() -> int:
    """Torch threads of the child: the cores this process may run on (the UI sleeps meanwhile)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


class ShapeRigger:
    """`Rigger.rig` for the "shape" predictor: no models, the joints along the splats' shape and
    distance weights (drive_core.rigging.shape_skeleton.shape_rig), as `drive rig --joints shape`."""

    def rig(self, g: Gaussians, steps: int | None = None, seed: int = 0, progress=None, keep=None,
            resample: tuple[str, ...] = (), fill: bool = False):
        """steps and seed do not apply (the shape skeleton is not sampled); keep, resample and fill
        (re-sampling a group or a chain) are refused with one line."""
        from drive_core.rigging.rigger import STAGES, RigResult
        from drive_core.rigging.shape_skeleton import shape_rig

        if keep is not None or resample or fill:
            raise DriveValueError("the shape skeleton is built whole from the shape: it has no samples to "
                                  "re-sample a group or chain from (pick GSDiff for that)")
        t0 = time.perf_counter()
        rig = shape_rig(g)
        if progress is not None:
            progress(STAGES[-1], 1.0)
        return RigResult(rig, timings={"shape skeleton and skinning": time.perf_counter() - t0})


def load_rigger(predictor: str = PREDICTORS[0]):
    """What rigs for `predictor` (PREDICTORS): the shipped Rigger with `worker_threads()` torch
    threads and that secondary-joint model, or a ShapeRigger."""
    if predictor == "shape":
        return ShapeRigger()
    from drive_core.rigging.rigger import Rigger

    return Rigger.from_pretrained(threads=worker_threads(), secondary=predictor)


def callable_name(fn: Callable) -> str:
    """"module:qualified.name" of a module-level callable, which the child imports."""
    name = f"{fn.__module__}:{fn.__qualname__}"
    if "<locals>" in name or fn.__module__ == "__main__":
        raise ValueError(f"{name}: the rigging process can only import a module-level callable")
    return name


def import_callable(name: str) -> Callable:
    module, _, qualname = name.partition(":")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


# ---------------------------------------------------------------------------------- messages
def gaussians_arrays(g: Gaussians) -> dict[str, np.ndarray]:
    """What the rigger reads of `g` (the per-splat extras stay behind)."""
    return {"means": g.means, "log_scales": g.log_scales, "quats": g.quats, "opacity_logits": g.opacity_logits,
            "sh": g.sh}


def skeleton_arrays(sk: Skeleton) -> dict:
    return {"names": list(sk.names), "parents": sk.parents, "positions": sk.positions, "groups": list(sk.groups)}


def arrays_skeleton(arrays: dict) -> Skeleton:
    """`skeleton_arrays` back into a Skeleton (checked by its constructor)."""
    return Skeleton(tuple(arrays["names"]), arrays["parents"], arrays["positions"], tuple(arrays["groups"]))


def samples_arrays(samples: SecondarySamples) -> dict:
    """SecondarySamples as plain arrays (its Clusters' four arrays, its kept joints as
    `skeleton_arrays` or None)."""
    c = samples.clusters
    return {"slots": samples.slots, "slot_groups": samples.slot_groups, "centres": c.centres, "p": c.p,
            "cluster_groups": c.groups, "chosen": c.chosen, "body": samples.body, "points": samples.points,
            "flow": samples.flow, "to_output": samples.to_output,
            "kept": None if samples.kept is None else skeleton_arrays(samples.kept),
            "part_points": samples.part_points, "part_labels": samples.part_labels,
            "part_interior": samples.part_interior}


def arrays_samples(arrays: dict) -> SecondarySamples:
    """`samples_arrays` back into SecondarySamples."""
    from drive_core.rigging.consensus import Clusters
    from drive_core.rigging.decoding import SecondarySamples

    kept = None if arrays["kept"] is None else arrays_skeleton(arrays["kept"])
    clusters = Clusters(arrays["centres"], arrays["p"], arrays["cluster_groups"], arrays["chosen"])
    return SecondarySamples(arrays["slots"], arrays["slot_groups"], clusters, arrays["body"], arrays["points"],
                            arrays["flow"], arrays["to_output"], kept, arrays["part_points"], arrays["part_labels"],
                            arrays["part_interior"])


def rig_arrays(rig: Rig, timings: dict[str, float], warnings, samples: SecondarySamples | None = None) -> dict:
    """A rig with its skin and secondary samples as plain values: the skin's points are left
    out (they are the requested means)."""
    return {**skeleton_arrays(rig.skeleton), "joint_index": rig.skin.joint_index,
            "joint_weight": rig.skin.joint_weight, "timings": {k: float(v) for k, v in timings.items()},
            "warnings": [str(w) for w in warnings], "samples": None if samples is None else samples_arrays(samples)}


def predicted_rig(arrays: dict, points: np.ndarray) -> PredictedRig:
    """`rig_arrays` back into a Rig skinning `points` (N, 3), checked by the Rig's own constructors."""
    skin = SkinWeights(points, arrays["joint_index"], arrays["joint_weight"])
    samples = None if arrays["samples"] is None else arrays_samples(arrays["samples"])
    return PredictedRig(Rig(arrays_skeleton(arrays), skin), dict(arrays["timings"]), tuple(arrays["warnings"]),
                        samples)


def rig_options(steps: int, seed: int, predictor: str, keep: Skeleton | None, resample: tuple[str, ...],
                fill: bool = False) -> dict:
    """A request's options: Rigger.rig's keywords (keep, resample and fill only when joints are
    kept) and the predictor."""
    options = {"steps": steps or None, "seed": seed, "predictor": predictor}
    if keep is not None:
        options.update(keep=skeleton_arrays(keep), resample=tuple(resample), fill=bool(fill))
    return options


def write_message(stream: BinaryIO, message: tuple) -> None:
    pickle.dump(message, stream, protocol=pickle.HIGHEST_PROTOCOL)
    stream.flush()


def read_message(stream: BinaryIO) -> tuple:
    """The next message; EOFError once the other side closed its end (or ended mid-message)."""
    try:
        return pickle.load(stream)
    except (pickle.UnpicklingError, ValueError, OSError) as exc:
        raise EOFError(str(exc)) from None


# ---------------------------------------------------------------------------------- child
def serve(load: Callable[[str], Any], requests: BinaryIO, replies: BinaryIO) -> int:
    """Load the default predictor's rigger (`load(predictor)`), then rig each request until
    `requests` ends, loading another predictor's rigger the first time a request names it.
    Returns the exit status."""
    send = lambda *message: write_message(replies, message)  # noqa: E731
    try:
        riggers = {PREDICTORS[0]: load(PREDICTORS[0])}
    except DriveError as exc:
        send("failed", str(exc))
        return 2
    except MemoryError:
        send("failed", OUT_OF_MEMORY)
        return 2
    from drive_core.rigging.rigger import STAGES

    send("ready", STAGES)
    while True:
        try:
            _, arrays, options = read_message(requests)
        except EOFError:
            return 0
        predictor = options.pop("predictor", PREDICTORS[0])
        if "keep" in options:
            options["keep"] = arrays_skeleton(options["keep"])
        try:
            if predictor not in riggers:
                riggers[predictor] = load(predictor)
            result = riggers[predictor].rig(Gaussians(**arrays),
                                            progress=lambda stage, fraction: send("progress", stage, fraction),
                                            **options)
        except DriveError as exc:
            send("failed", str(exc))
        except MemoryError:
            send("failed", OUT_OF_MEMORY)
        except Exception as exc:  # a bug: the traceback goes to the terminal, the user gets one line
            traceback.print_exc()
            send("failed", f"{type(exc).__name__}: {exc}")
        else:
            send("rigged", rig_arrays(result.rig, result.timings, result.warnings, getattr(result, "samples", None)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.rig_worker", description=__doc__.splitlines()[0])
    parser.add_argument("--load", required=True, metavar="MODULE:CALLABLE",
                        help="what returns the rigger of a predictor (PREDICTORS), e.g. "
                        "app.rig_worker:load_rigger (the shipped models)")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C in the studio's terminal is the studio's to handle
    if hasattr(os, "nice"):
        os.nice(WORKER_NICENESS)
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    try:
        return serve(import_callable(args.load), sys.stdin.buffer, replies)
    except BrokenPipeError:  # the studio went away
        return 0


if __name__ == "__main__":
    sys.exit(main())

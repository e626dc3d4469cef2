"""The rigger's benchmark on the synthetic split (`drive eval --models DIR --data DATASET`): every
figure of docs/method.md#metrics for the shipped models, the baselines and the skinning ablations,
in one report.

**Synthetic split** (`evaluate_synthetic`): rows of one split of the packed dataset
(drive_core.training.trainset; row i is manifest sample i), in the canonical frame, so the
character height is 1 and distances are already fractions of it.

* Reference skeleton: the packed row's joints (25 body joints in BODY_JOINTS order, then the
  secondary joints, up to MAX_JOINTS), body joints the source lacked (`body_present`) dropped.
* GSDiff: `Rigger.predict_canonical` on the packed row (body + other joints, BoneFlow + MST
  bones; the part classifier labels the sample file's Gaussians, as `drive rig` labels the
  input's; body joints are not pulled inside), scored on the body subset and on all joints.
* Baselines: the regression baseline (`DIR/baselines/regression.pt`, stage "regression", body
  joints; with `DIR/baselines/other_regression.pt`, stage "other_regression", also the secondary
  joints, connected by the rigger's own BoneFlow + MST and scored on all joints like GSDiff) and
  GSDiff without the kNN condition (`DIR/baselines/body_noknn.pt`, stage "body" trained with
  local_k=0; body joints). Each has its own encoders. A missing file, or a body_noknn.pt whose
  model config has local_k != 0, is skipped with a note.
* Body subset, on both sides: the joints whose names are in BODY_JOINTS *and* in the
  reference (`body_subsets`); "all" is every joint of each side.
* Skinning with the reference skeleton as input, over ALL Gaussians of each character (the
  sample file, `read_sample`, against its stored top-4 weights); the encoders read the packed
  row. Three methods: "learned" (`Rigger.skin_canonical`), "s_init" (top-4 of S_init over the
  K_CANDIDATES nearest bones, drive_core.rigging.skinning.initial_weights) and "nearest" (all
  weight on the nearest bone by the skinning distance). Figures are drive_core.metrics.skin_scores,
  pooled over one character's points (computed in chunks, `skin_figures`), then averaged over
  characters.

**Real characters** are scored by drive_core.evaluation.real (`drive eval --real`, `--rigged`),
which builds on the small pieces below (subsets, skeleton and skinning figures, means).

The report (`run_benchmark`) is plain JSON-able data with NaN where a figure is undefined;
`json_ready` turns NaN into null for a strict JSON file; `format_report` prints the tables.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from drive_core.errors import DriveError
from drive_core.metrics import JOINT_TOLERANCE, SkinScores, filter_weights, skeleton_scores
from drive_core.progress import Progress
from drive_core.rigging.inputs import RigInputs
from drive_core.rigging.rigger import DEFAULT_STEPS, Rigger, default_model_dir
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, GROUPS, Skeleton
from drive_core.atomic import write_atomic
from drive_core.axes import AXES
from drive_core.data.sample import read_sample
from drive_core.rigging.checkpoints import load_checkpoint
from drive_core.rigging.predictors import predictor_registry
from drive_core.rigging.skinning import distance_skin, nearest_bones
from drive_core.training.trainset import load_trainset

#: (key, file under the models folder, stage, label) of each body-joint baseline.
BASELINES = (("regression", "baselines/regression.pt", "regression", "Regression baseline"),
             ("gsdiff_noknn", "baselines/body_noknn.pt", "body", "GSDiff without kNN"))
#: (key of the body baseline it completes, file, stage) of the secondary-joint baseline: with it,
#: the regression baseline predicts every joint and is scored on all joints too.
SECONDARY_BASELINE = ("regression", "baselines/other_regression.pt", "other_regression")
#: (key, label) of the skinning methods.
SKIN_METHODS = (("learned", "learned (SkinNet)"), ("s_init", "S_init (top-4)"), ("nearest", "nearest bone"))
SKELETON_KEYS = ("cd_j2j", "cd_j2b", "cd_b2b", "iou", "precision", "recall")
SKIN_KEYS = ("l1", "precision", "recall")
#: Points per chunk when scoring skin weights densely.
SKIN_CHUNK = 16384
_BODY = frozenset(BODY_JOINTS)


# ----------------------------------------------------------------------------- small pieces
def row_inputs(arrays: dict, row: int) -> RigInputs:
    """The rigger's inputs of one packed row (colours back to [0, 1], uv to float32)."""
    return RigInputs(points=np.ascontiguousarray(arrays["points"][row], dtype=np.float32),
                     colors=np.ascontiguousarray(arrays["colors"][row], dtype=np.float32) / 255.0,
                     views=np.ascontiguousarray(arrays["views"][row]),
                     uv=np.ascontiguousarray(arrays["uv"][row], dtype=np.float32))


def row_skeleton(arrays: dict, row: int) -> Skeleton:
    """The reference skeleton of one packed row: BODY_JOINTS names for the body joints (those
    the source lacked dropped, their children re-attached), "secondary_K" for the rest."""
    n = int(arrays["joint_count"][row])
    names = tuple(BODY_JOINTS) + tuple(f"secondary_{k}" for k in range(n - len(BODY_JOINTS)))
    sk = Skeleton(names, arrays["parents"][row, :n].astype(np.int32), arrays["joints"][row, :n].astype(np.float32),
                  tuple(GROUPS[g] for g in arrays["groups"][row, :n]))
    keep = np.ones(n, dtype=bool)
    keep[:len(BODY_JOINTS)] = arrays["body_present"][row]
    return sk.subset(keep)[0]


def body_skeleton(positions: np.ndarray) -> Skeleton:
    """(25, 3) joints in BODY_JOINTS order -> the body skeleton."""
    return Skeleton(tuple(BODY_JOINTS), np.array(BODY_PARENTS, dtype=np.int32), np.asarray(positions, np.float32),
                    ("body",) * len(BODY_JOINTS))


def body_subsets(pred: Skeleton, ref: Skeleton) -> tuple[Skeleton, Skeleton]:
    """Both skeletons cut to the joints whose names are in BODY_JOINTS and in the reference."""
    names = {n for n in ref.names if n in _BODY}
    cut = lambda s: s.subset(np.array([n in names for n in s.names], dtype=bool))[0]  # noqa: E731
    return cut(pred), cut(ref)


def skeleton_figures(pred: Skeleton, ref: Skeleton, height: float, tolerance: float) -> dict:
    return asdict(skeleton_scores(pred, ref, height, tolerance))


def _dense(index: np.ndarray, weight: np.ndarray, joints: int) -> np.ndarray:
    out = np.zeros((len(index), joints), dtype=np.float64)
    np.add.at(out, (np.repeat(np.arange(len(index)), index.shape[1]), index.ravel()), weight.ravel())
    return out


def skin_figures(pred_index: np.ndarray, pred_weight: np.ndarray, ref_index: np.ndarray, ref_weight: np.ndarray,
                 joints: int, chunk: int = SKIN_CHUNK) -> dict:
    """drive_core.metrics.skin_scores of sparse rows (N, k) against sparse rows (N, k') over
    `joints` joints, computed `chunk` points at a time (filtering is per row, so this is exact):
    {"precision", "recall", "l1", "points"}."""
    both = on_pred = on_ref = 0
    l1 = 0.0
    n = len(ref_index)
    for s in range(0, n, chunk):
        w_hat = filter_weights(_dense(pred_index[s:s + chunk], pred_weight[s:s + chunk], joints))
        w = _dense(ref_index[s:s + chunk], ref_weight[s:s + chunk], joints)
        hat, ref = w_hat > 0, w > 0
        both += int((hat & ref).sum())
        on_pred += int(hat.sum())
        on_ref += int(ref.sum())
        l1 += float(np.abs(w_hat - w).sum())
    ratio = lambda a, b: a / b if b else math.nan  # noqa: E731
    return asdict(SkinScores(precision=ratio(both, on_pred), recall=ratio(both, on_ref),
                             l1=l1 / n if n else math.nan, points=n))


def baseline_weights(points: np.ndarray, skeleton: Skeleton, chunk: int = 8192) -> dict:
    """{"s_init": (index (N, 4), weight (N, 4)), "nearest": (index (N, 1), weight (N, 1))} for
    canonical points (N, 3) and a canonical skeleton."""

    joints = torch.from_numpy(skeleton.positions.astype(np.float32))
    parents = torch.from_numpy(skeleton.parents.astype(np.int64))
    p = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float32)).reshape(-1, 3)
    near = [nearest_bones(p[s:s + chunk], joints, parents, 1).index[:, 0].numpy() for s in range(0, len(p), chunk)]
    nearest = (np.concatenate(near) if near else np.zeros(0, np.int64))[:, None]
    return {"s_init": distance_skin(p, joints, parents, chunk),
            "nearest": (nearest, np.ones(nearest.shape, np.float32))}


def _nanmean(values) -> float:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return math.fsum(vals) / len(vals) if vals else math.nan


def mean_figures(rows: list[dict | None], keys) -> dict:
    """Mean of each key over the dicts given (None skipped, NaN skipped), and their count."""
    rows = [r for r in rows if r is not None]
    out = {k: _nanmean(r[k] for r in rows) for k in keys}
    out["count"] = len(rows)
    return out


def _axis_name(v: np.ndarray) -> str:
    return max(AXES, key=lambda a: float(np.dot(AXES[a], v)))


def detected_axes(rotation: np.ndarray) -> tuple[str, str]:
    """(up, facing) in the file's axes of a file -> canonical rotation (its rows 1 and 2)."""
    rotation = np.asarray(rotation, dtype=np.float64)
    return _axis_name(rotation[1]), _axis_name(rotation[2])


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


# ----------------------------------------------------------------------------- baselines
def load_baseline(models: Path, file: str, stage_name: str):
    """(stage, model) of a baseline checkpoint, or (None, note) when it cannot be used."""

    path = Path(models) / file
    if not path.exists():
        return None, f"{path}: missing, baseline skipped"
    try:
        payload = load_checkpoint(path, stage_name)
        config = payload["config"].get("model", {})
        if file.endswith("body_noknn.pt") and config.get("local_k", None) != 0:
            return None, (f"{path}: its model config has local_k={config.get('local_k')!r}, not 0 (not the no-kNN "
                          "ablation), baseline skipped")
        stage = predictor_registry()[stage_name]
        model = stage.build(config)
        model.load_state_dict(payload["state"])
    except (DriveError, RuntimeError, KeyError) as exc:
        return None, f"{path}: cannot be loaded ({_error(exc)}), baseline skipped"
    model.eval()
    return (stage, model), ""


# ----------------------------------------------------------------------------- synthetic split
def evaluate_synthetic(rigger, models: Path, data: Path, split: str = "test", limit: int = 0, steps: int | None = None,
                       seed: int = 0, tolerance: float = JOINT_TOLERANCE, progress: bool = True) -> dict:
    """The synthetic-split part of the report (see the module docstring)."""

    data = Path(data)
    manifest = json.loads((data / "manifest.json").read_text()) if (data / "manifest.json").exists() else None
    ts = load_trainset(data, progress=progress)
    if manifest is None or len(manifest["samples"]) != len(ts):
        raise DriveError(f"{data}: the manifest and the packed set disagree")
    rows = ts.indices(split)
    if limit:
        rows = rows[:limit]
    if len(rows) == 0:
        raise DriveError(f"{data}: the {split} split has no samples")
    notes = []
    baselines = {}
    for key, file, stage_name, _ in BASELINES:
        loaded, note = load_baseline(models, file, stage_name)
        if loaded is None:
            notes.append(note)
        else:
            baselines[key] = loaded
    secondary = None
    if SECONDARY_BASELINE[0] in baselines:
        secondary, note = load_baseline(models, SECONDARY_BASELINE[1], SECONDARY_BASELINE[2])
        if secondary is None:
            notes.append(note.replace("baseline skipped", "the regression baseline is scored on body joints only"))
    per_row = []
    with Progress(len(rows), f"synthetic {split} split", enabled=progress) as bar:
        for row in rows:
            row = int(row)
            entry = {"row": row, "file": manifest["samples"][row]["file"]}
            ref = row_skeleton(ts.arrays, row)
            inputs = row_inputs(ts.arrays, row)
            sample = read_sample(data / entry["file"])
            t0 = time.perf_counter()
            pred, enc = rigger.predict_canonical(inputs, steps, seed, canonical=sample.gaussians)
            entry["seconds"] = time.perf_counter() - t0
            pb, rb = body_subsets(pred, ref)
            entry["gsdiff"] = {"body": skeleton_figures(pb, rb, 1.0, tolerance),
                               "all": skeleton_figures(pred, ref, 1.0, tolerance)}
            tensors = inputs.tensors()
            for key, (stage, model) in baselines.items():
                with torch.no_grad():
                    joints = stage.predict(model, model.encoders(*tensors), steps or DEFAULT_STEPS["body"],
                                           torch.Generator().manual_seed(seed))[0].numpy()
                pb, rb = body_subsets(body_skeleton(joints), ref)
                entry[key] = {"body": skeleton_figures(pb, rb, 1.0, tolerance)}
                if secondary is not None and key == SECONDARY_BASELINE[0]:
                    other_stage, other_model = secondary
                    with torch.no_grad():
                        pos, grp = other_stage.predict(other_model, other_model.encoders(*tensors))[0]
                    full = rigger.connect_joints(joints, pos.numpy(), grp.numpy(), inputs, enc)
                    entry[key]["all"] = skeleton_figures(full, ref, 1.0, tolerance)
            points = sample.gaussians.means
            ref_skin = sample.skin
            weights = {"learned": rigger.skin_canonical(enc, sample.skeleton, points),
                       **baseline_weights(points, sample.skeleton)}
            entry["skin"] = {m: skin_figures(*weights[m], ref_skin.joint_index, ref_skin.joint_weight,
                                             len(sample.skeleton)) for m, _ in SKIN_METHODS}
            per_row.append(entry)
            bar.advance()
    methods = {"gsdiff": {"label": "GSDiff (body + other + bones)",
                          "body": mean_figures([r["gsdiff"]["body"] for r in per_row], SKELETON_KEYS),
                          "all": mean_figures([r["gsdiff"]["all"] for r in per_row], SKELETON_KEYS)}}
    for key, file, _, label in BASELINES:
        if key in baselines:
            scored_all = secondary is not None and key == SECONDARY_BASELINE[0]
            methods[key] = {"label": label, "file": str(Path(models) / file),
                            "body": mean_figures([r[key]["body"] for r in per_row], SKELETON_KEYS),
                            "all": mean_figures([r[key]["all"] for r in per_row], SKELETON_KEYS) if scored_all else None}
            if scored_all:
                methods[key]["secondary_file"] = str(Path(models) / SECONDARY_BASELINE[1])
        else:
            methods[key] = {"label": label, "file": str(Path(models) / file), "skipped": True}
    skin = {m: {"label": label, **mean_figures([r["skin"][m] for r in per_row], SKIN_KEYS)}
            for m, label in SKIN_METHODS}
    return {"data": str(data), "split": split, "characters": len(per_row), "steps": steps, "seed": seed,
            "height": 1.0, "seconds_per_character": _nanmean(r["seconds"] for r in per_row),
            "methods": methods, "skinning": skin, "notes": notes, "rows": per_row}


# ----------------------------------------------------------------------------- the whole report
def run_benchmark(models: str | Path | None = None, data: str | Path | None = None, split: str = "test",
                  limit: int = 0, steps: int | None = None, seed: int = 0, tolerance: float = JOINT_TOLERANCE,
                  threads: int | None = None, progress: bool = True, geometry: dict | None = None) -> dict:
    """Load the models in `models` (default: the shipped ones) and score the synthetic split of
    `data`; geometry: Rigger's steps after learning to turn off ({"symmetric": False, ...};
    the pull inside stays off for the synthetic rows). Returns the report (NaN where undefined)."""

    models = Path(models) if models else default_model_dir()
    steps_on = {**(geometry or {}), "pull_inside": False}
    t0 = time.perf_counter()
    rigger = Rigger.from_pretrained(models, threads=threads, **steps_on)
    report = {"format": "drive-rig-benchmark", "version": 2, "models": str(models), "tolerance": tolerance,
              "steps": steps, "seed": seed, **rigger.geometry(exclude=("pull_inside",)),
              "model_load_seconds": time.perf_counter() - t0, "synthetic": None}
    if data is not None:
        report["synthetic"] = evaluate_synthetic(rigger, models, Path(data), split, limit, steps, seed, tolerance,
                                                 progress)
    return report


def json_ready(value):
    """`value` as strict-JSON data: NaN and infinities -> None, numpy scalars and arrays -> Python."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


# ----------------------------------------------------------------------------- tables
WIDTH = 7
#: (header, key, scale): CD in % of the height, IoU / P / R in %.
SKELETON_COLUMNS = (("J2J", "cd_j2j", 100), ("J2B", "cd_j2b", 100), ("B2B", "cd_b2b", 100),
                    ("IoU", "iou", 100), ("P", "precision", 100), ("R", "recall", 100))
SKIN_COLUMNS = (("L1", "l1", 1), ("P", "precision", 100), ("R", "recall", 100))


def _cell(value, scale: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return f"{'-':>{WIDTH}}"
    return f"{scale * value:>{WIDTH}.2f}"


def _title(text: str, width: int) -> str:
    return f"{' ' + text + ' ':-^{width - 1}} "


def _table(rows: list[tuple[str, list[dict | None]]], groups: list[tuple[str, tuple]]) -> list[str]:
    """rows: (label, one figures dict (or None) per group); groups: (title, columns)."""
    name_width = max(6, *(len(label) for label, _ in rows))
    head = " " * (name_width + 1) + "".join(_title(t, len(cols) * WIDTH) for t, cols in groups)
    columns = f"{'method':<{name_width}} " + "".join(f"{h:>{WIDTH}}" for _, cols in groups for h, _, _ in cols)
    lines = [head.rstrip(), columns]
    for label, figures in rows:
        cells = "".join(_cell(None if f is None else f.get(k), s) for f, (_, cols) in zip(figures, groups)
                        for _, k, s in cols)
        lines.append(f"{label:<{name_width}} {cells}")
    return lines


def format_report(report: dict) -> list[str]:
    """The report's tables: methods as rows, metrics as columns."""
    steps = report["steps"] or f"body {DEFAULT_STEPS['body']}, other {DEFAULT_STEPS['other']}"
    lines = [f"models {report['models']} (loaded in {report['model_load_seconds']:.2f} s), {steps} sampling "
             f"steps, seed {report['seed']}, match tolerance {100 * report['tolerance']:g}% of the height; "
             "CD-J2J/J2B/B2B in % of the height, IoU/P/R in %, skin L1 per point (0 to 2)"]
    syn = report.get("synthetic")
    if syn:
        lines += ["", f"Synthetic {syn['split']} split of {syn['data']}: {syn['characters']} character(s), canonical "
                  f"frame (height 1); GSDiff {syn['seconds_per_character']:.2f} s per character"]
        rows = []
        for key, m in syn["methods"].items():
            if m.get("skipped"):
                continue
            rows.append((m["label"], [m["body"], m["all"]]))
        lines += _table(rows, [("body joints", SKELETON_COLUMNS), ("all joints", SKELETON_COLUMNS)])
        lines += [f"  note: {n}" for n in syn["notes"]]
        lines += ["", "Skinning with the reference skeleton as input, over all Gaussians (mean over characters)"]
        lines += _table([(s["label"], [s]) for s in syn["skinning"].values()], [("skin", SKIN_COLUMNS)])
    return lines


def write_report(path: str | Path, report: dict) -> None:
    """The report as strict JSON, written atomically."""

    write_atomic(path, [json.dumps(json_ready(report), indent=1, allow_nan=False).encode("utf-8")])


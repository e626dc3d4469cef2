"""The rigger on real rigged characters (`drive eval --real ROOT --split val` and `drive eval --rigged DIR`):
one row per file, means per category, one table per set.

**Sets.** `--real ROOT`: the rows of ROOT/index.json (`rows`: split, category, format, file
relative to ROOT, status) of one split, optionally of some categories only (realistic, stylised,
nonhuman); rows whose file was not fetched (or an FBX where assimp is missing) are listed as skipped or
failed. `--rigged DIR`: every .glb/.gltf/.vrm/.fbx file of a folder; its category is "humanoid" when the importer finds a
humanoid (`RiggedMesh.humanoid`), else "nonhuman". The humanoid mean pools the categories in
HUMANOID_CATEGORIES (realistic + stylised, or humanoid).

**A file.** Imported by drive_core.io.gltf.load_rigged (body joints renamed to VRoid names),
sampled to `n_splats` Gaussians by drive_core.data.rigged_sample.rigged_sample (+Y up, facing +Z,
the file's units), H = the reference's +Y extent of its skin points
(drive_core.metrics.character_height). Joint predictors, each scored the same way:

* "gsdiff": the full `Rigger.rig`, orientation detected.
* "regression": the same with `Rigger.from_pretrained(joints="regression")` (when its files exist).
* "template" (a floor): the mean body skeleton of the synthetic characters (`template_body`: the
  25 BODY_JOINTS of generate_character(seed, config=T_POSE) for TEMPLATE_SEEDS, the T-pose
  characters the shipped models were trained on, each expressed in its Gaussians' robust bounding
  box as fractions (0..1 per axis), then averaged), stretched per axis over the file's robust
  bounding box (`Gaussians.robust_bounds`) in the reference's orientation (+Y up, +Z facing):
  its orientation is GIVEN, not detected.
* "shape": `drive rig --joints shape`'s skeleton (drive_core.rigging.shape_skeleton: joints along
  the shape, for characters that are not humanoid), from the file's opaque means; no models.

Figures of a predictor (`joint_figures`): body and all-joint skeleton scores (IoU at `tolerance`
H, drive_core.metrics), the body MEAN JOINT ERROR (`mean_joint_error`: mean distance between
same-named body joints / H), the predicted joint count (beside the reference's) and the share of
predicted core body joints (BODY_JOINTS without the *_End joints) INSIDE the character
(`drive_core.rigging.refine.inside_mask`, the test the rigger pulls joints in with: of 14
rays from the joint, 6 along the axes and 8 to the cube corners, at least INSIDE_MIN_HITS = 12
pass within INSIDE_RADIUS = 0.01 H of a Gaussian mean before INSIDE_REACH = 0.25 H; a joint in a
limb misses along the limb's two directions and stays inside, one outside the surface sees it in
few directions).

Per file, whatever the predictor: skinning L1 with the reference skeleton given and the
orientation given (+Y, +Z) over `skin_points` of the Gaussians (a fixed random subset):
"learned" (`Rigger.skin`: SkinNet, or S_init's distance weights for a reference skeleton that
names no humanoid body joint), "nearest" (all weight on the nearest bone, a floor) and "s_init";
ORIENTATION under the 24 axis-aligned turns (`orientation_turns`: the Gaussians turned by each
CUBE_ROTATIONS[k], only the rigger's orientation step run, counted right when it brings back +Y
up and +Z facing).

A file that fails is a row with its error on one line; the report (`run_real`) is JSON-able
(NaN where undefined; benchmark.json_ready makes strict JSON).
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from drive_core.data.real_characters import FETCHED, read_index
from drive_core.data.rigged_sample import rigged_sample
from drive_core.data.synthetic import T_POSE, generate_character
from drive_core.errors import DriveError
from drive_core.evaluation.benchmark import (_error, baseline_weights, body_subsets, body_skeleton, detected_axes,
                                             mean_figures, skeleton_figures, skin_figures)
from drive_core.gaussians import Gaussians
from drive_core.io.gltf import load_rigged
from drive_core.metrics import JOINT_TOLERANCE, character_height
from drive_core.progress import Progress
from drive_core.io.rigged_document import DOCUMENT_EXTENSIONS
from drive_core.rig import Rig
from drive_core.rigging.orientation import CUBE_ROTATIONS
from drive_core.rigging.refine import INSIDE_MIN_HITS, INSIDE_RADIUS, INSIDE_REACH, inside_mask
from drive_core.rigging.inputs import MIN_OPACITY
from drive_core.rigging.rigger import Rigger, default_model_dir
from drive_core.rigging.shape_skeleton import shape_skeleton
from drive_core.skeleton import BODY_JOINTS, CORE_BODY_JOINTS, Skeleton

CATEGORIES = ("realistic", "stylised", "nonhuman")
#: Categories pooled in the humanoid mean ("humanoid" is a --rigged folder's own category).
HUMANOID_CATEGORIES = ("realistic", "stylised", "humanoid")
#: index.json formats the importer reads (the others are skipped); fbx through assimp.
READ_FORMATS = ("glb", "gltf", "vrm0", "vrm1", "vrm", "fbx")
PREDICTORS = (("gsdiff", "GSDiff"), ("regression", "regression"), ("template", "template"), ("shape", "shape"))
TEMPLATE_SEEDS = tuple(range(8))
TEMPLATE_SPLATS = 4000
#: Gaussians of a file scored for skinning (a fixed random subset; 0: all).
SKIN_POINTS = 20_000
_BODY = frozenset(BODY_JOINTS)
_CORE = frozenset(CORE_BODY_JOINTS)


# ----------------------------------------------------------------------------- inside
def inside_share(pred: Skeleton, points: np.ndarray, height: float) -> tuple[float, int]:
    """(share of pred's core body joints (CORE_BODY_JOINTS names) inside the cloud (N, 3), their
    count); NaN when pred has none."""
    keep = [i for i, n in enumerate(pred.names) if n in _CORE]
    if not keep:
        return float("nan"), 0
    return float(inside_mask(pred.positions[keep], points, height).mean()), len(keep)


# ----------------------------------------------------------------------------- joint figures
def mean_joint_error(pred: Skeleton, ref: Skeleton, height: float) -> float:
    """Mean distance between the same-named body joints (BODY_JOINTS names in both), / height;
    NaN when they share none."""
    where = {n: i for i, n in enumerate(pred.names)}
    pairs = [(where[n], i) for i, n in enumerate(ref.names) if n in _BODY and n in where]
    if not pairs:
        return float("nan")
    p, r = (np.array(ix) for ix in zip(*pairs))
    d = np.linalg.norm(pred.positions[p].astype(np.float64) - ref.positions[r].astype(np.float64), axis=1)
    return float(d.mean() / height)


def joint_figures(pred: Skeleton, ref: Skeleton, points: np.ndarray, height: float, tolerance: float) -> dict:
    """One predictor's figures on one file: {"body", "all" (skeleton scores), "body_mje",
    "joints", "inside", "inside_joints"}; pred, ref and points (N, 3) in one frame."""
    pb, rb = body_subsets(pred, ref)
    share, counted = inside_share(pred, points, height)
    return {"body": skeleton_figures(pb, rb, height, tolerance), "all": skeleton_figures(pred, ref, height, tolerance),
            "body_mje": mean_joint_error(pred, ref, height), "joints": len(pred), "inside": share,
            "inside_joints": counted}


# ----------------------------------------------------------------------------- orientation
def orientation_turns(orient: Callable[[Gaussians], np.ndarray], g: Gaussians) -> int:
    """How many of the 24 CUBE_ROTATIONS turns of `g` (+Y up, +Z facing) `orient` (turned
    Gaussians -> (3, 3) rotation to +Y up / +Z facing) undoes: rot @ turn keeps +Y up, +Z facing."""
    hits = 0
    for turn in CUBE_ROTATIONS:
        rot = np.asarray(orient(g.replace(means=(g.means.astype(np.float64) @ turn.T).astype(np.float32))))
        hits += detected_axes(rot @ turn) == ("+Y", "+Z")
    return hits


def rigger_orientation(rigger: Rigger) -> Callable[[Gaussians], np.ndarray]:
    """The rigger's orientation step alone: Gaussians -> (3, 3) rotation."""
    return lambda g: rigger.orientation(g, None, None)[0]


# ----------------------------------------------------------------------------- template
@functools.lru_cache(maxsize=4)
def template_body(seeds: tuple[int, ...] = TEMPLATE_SEEDS, n_splats: int = TEMPLATE_SPLATS) -> np.ndarray:
    """(25, 3) float64: the mean BODY_JOINTS skeleton of the T-pose synthetic characters of
    `seeds`, as fractions (0..1 per axis) of each character's robust Gaussian bounding box."""
    boxes = []
    for seed in seeds:
        c = generate_character(int(seed), n_splats=n_splats, config=T_POSE)
        lo, hi = c.gaussians.robust_bounds()
        boxes.append((c.skeleton.positions[:len(BODY_JOINTS)] - lo) / np.maximum(hi - lo, 1e-9))
    return np.mean(boxes, axis=0)


def template_skeleton(template: np.ndarray, g: Gaussians) -> Skeleton:
    """The template (25, 3) in box fractions stretched over g's robust bounding box (g +Y up,
    +Z facing) -> the 25-joint body skeleton in g's frame."""
    lo, hi = g.robust_bounds()
    return body_skeleton(lo + np.asarray(template) * (hi - lo))


# ----------------------------------------------------------------------------- sets
@dataclass(frozen=True)
class Entry:
    """One file of a set: path, the name shown, category (None: from the importer), format, and
    why it is skipped ("" when it is scored)."""

    path: Path
    name: str
    category: str | None
    format: str
    skip: str = ""


def rigged_files(folder: Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise DriveError(f"{folder}: no such folder of rigged files")
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in DOCUMENT_EXTENSIONS)


def folder_entries(folder: Path) -> list[Entry]:
    """Every .glb/.gltf/.vrm file of `folder`, category from the importer."""
    return [Entry(p, p.name, None, p.suffix.lower().lstrip(".")) for p in rigged_files(folder)]


def index_entries(root: Path, split: str, categories=CATEGORIES, limit: int = 0) -> list[Entry]:
    """The rows of root/index.json in `split` and `categories`, at most `limit` per category
    (0: all), by category then file; unreadable formats and missing files marked skipped."""
    rows = read_index(root)
    out = []
    for category in categories:
        chosen = sorted((r for r in rows if r.get("split") == split and r.get("category") == category),
                        key=lambda r: r["file"])
        for r in chosen[:limit or None]:
            path = Path(root) / r["file"]
            skip = ""
            if r.get("format") not in READ_FORMATS:
                skip = f"{r.get('format')}: not read by the importer"
            elif r.get("status") not in FETCHED or not path.is_file():
                skip = f"not fetched (status {r.get('status')})"
            out.append(Entry(path, r["file"], category, str(r.get("format")), skip))
    return out


# ----------------------------------------------------------------------------- one file
def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _skin_subset(count: int, size: int, seed: int) -> np.ndarray:
    """(min(size, count),) sorted indices of the Gaussians scored for skinning."""
    if not size or size >= count:
        return np.arange(count)
    return np.sort(np.random.default_rng(seed).choice(count, size, replace=False))


def skinning_figures(rigger: Rigger, g: Gaussians, ref: Skeleton, ref_skin, keep: np.ndarray) -> dict:
    """{"learned", "nearest", "s_init"}: skin figures over g.means[keep] with the reference
    skeleton `ref` and the orientation (+Y, +Z) given."""
    pts = g.means[keep]
    learned = rigger.skin(g, ref, skin_points=pts, up="+Y", facing="+Z")
    to_canonical = rigger.canonical_transform(g, "+Y", "+Z")[0]
    pts_c = (pts.astype(np.float64) @ to_canonical[:3, :3].T + to_canonical[:3, 3]).astype(np.float32)
    weights = {"learned": (learned.joint_index, learned.joint_weight),
               **baseline_weights(pts_c, ref.transformed(to_canonical))}
    return {m: skin_figures(*weights[m], ref_skin.joint_index[keep], ref_skin.joint_weight[keep], len(ref))
            for m in ("learned", "nearest", "s_init")}


def evaluate_file(riggers: dict, entry: Entry, template: np.ndarray, n_splats: int = 100_000,
                  steps: int | None = None, seed: int = 0, tolerance: float = JOINT_TOLERANCE,
                  skin_points: int = SKIN_POINTS, observe: Callable | None = None) -> dict:
    """One file's row (see the module docstring); raises on a file that fails. riggers:
    {"gsdiff": Rigger, "regression": Rigger or None}. observe(name, Gaussians, GSDiff's skeleton,
    reference skeleton), when given, sees each file (a contact sheet's tiles)."""
    mesh = load_rigged(entry.path)
    rs = rigged_sample(mesh, n_splats=n_splats, seed=seed)
    ref, g = rs.skeleton, rs.gaussians
    height, _ = character_height(Rig(ref, rs.skin))
    row = {"humanoid": bool(mesh.humanoid), "naming": mesh.naming, "height": height, "gaussians": len(g),
           "reference_joints": len(ref), "body_names": [n for n in BODY_JOINTS if n in set(ref.names)]}
    methods, seconds, detected = {}, {}, None
    for key, rigger in riggers.items():
        if rigger is None:
            methods[key] = None
            continue
        t0 = time.perf_counter()
        result = rigger.rig(g, skin_points=g.means[:1], steps=steps, seed=seed, source=entry.name)
        seconds[key] = time.perf_counter() - t0
        methods[key] = joint_figures(result.rig.skeleton, ref, g.means, height, tolerance)
        if key == "gsdiff" and observe is not None:
            observe(entry.name, g, result.rig.skeleton, ref)
        if key == "gsdiff":
            up, facing = detected_axes(result.rotation)
            detected = {"up": up, "facing": facing, "ok": (up, facing) == ("+Y", "+Z"),
                        "confidence": float(result.orientation_confidence), "warnings": list(result.warnings)}
    methods["template"] = joint_figures(template_skeleton(template, g), ref, g.means, height, tolerance)
    methods["shape"] = joint_figures(shape_skeleton(g.means[g.opacities >= MIN_OPACITY]), ref, g.means, height,
                                     tolerance)
    keep = _skin_subset(len(g), skin_points, seed)
    row.update(methods=methods, rig_seconds=seconds, orientation={
        **(detected or {}), "turns_ok": orientation_turns(rigger_orientation(riggers["gsdiff"]), g),
        "turns": len(CUBE_ROTATIONS)}, skin=skinning_figures(riggers["gsdiff"], g, ref, rs.skin, keep))
    return row


def file_row(riggers: dict, entry: Entry, template: np.ndarray, **options) -> dict:
    """evaluate_file's row with "file", "category", "format", "status" (scored, failed, skipped),
    "error" (one line or None) and "warnings" (those raised while reading the file)."""
    row = {"file": entry.name, "category": entry.category, "format": entry.format, "error": None, "warnings": []}
    if entry.skip:
        return {**row, "status": "skipped", "skip": entry.skip}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scored = evaluate_file(riggers, entry, template, **options)
        except Exception as exc:  # any failure of one file is that file's row, not the run's end
            return {**row, "status": "failed", "error": _one_line(_error(exc)),
                    "category": entry.category or "failed", "warnings": [_one_line(w.message) for w in caught]}
    category = entry.category or ("humanoid" if scored["humanoid"] else "nonhuman")
    return {**row, **scored, "category": category, "status": "scored",
            "warnings": [_one_line(w.message) for w in caught]}


# ----------------------------------------------------------------------------- a set
#: (key, figure of joint_figures) averaged per predictor.
METHOD_KEYS = ("body_iou", "body_mje", "all_iou", "joints", "inside")


def _flat(figures: dict | None) -> dict | None:
    """joint_figures -> {METHOD_KEYS} (None stays None)."""
    if figures is None:
        return None
    return {"body_iou": figures["body"]["iou"], "body_mje": figures["body_mje"], "all_iou": figures["all"]["iou"],
            "joints": float(figures["joints"]), "inside": figures["inside"]}


def summary(rows: list[dict]) -> dict:
    """Means over the scored rows (NaN skipped): {"files", "reference_joints", "turns_ok",
    predictor key: {METHOD_KEYS, "count"} or None, "skin": {method: {"l1", ...}}}."""
    rows = [r for r in rows if r["status"] == "scored"]
    out = {"files": len(rows), **mean_figures([{"reference_joints": float(r["reference_joints"]),
                                                "turns_ok": float(r["orientation"]["turns_ok"])} for r in rows],
                                               ("reference_joints", "turns_ok"))}
    out.pop("count")
    for key, _ in PREDICTORS:
        scored = [_flat(r["methods"].get(key)) for r in rows]
        out[key] = mean_figures(scored, METHOD_KEYS) if any(s is not None for s in scored) else None
    out["skin"] = {m: mean_figures([r["skin"][m] for r in rows], ("l1", "precision", "recall"))
                   for m in ("learned", "nearest", "s_init")}
    return out


def set_means(rows: list[dict]) -> dict:
    """{"categories": {category: summary} in CATEGORIES order then the others, "humanoid"
    (HUMANOID_CATEGORIES pooled), "all"}."""
    seen = [c for c in CATEGORIES + ("humanoid",) if any(r["category"] == c for r in rows)]
    seen += sorted({r["category"] for r in rows} - set(seen))
    return {"categories": {c: summary([r for r in rows if r["category"] == c]) for c in seen},
            "humanoid": summary([r for r in rows if r["category"] in HUMANOID_CATEGORIES]), "all": summary(rows)}


def evaluate_set(riggers: dict, entries: list[Entry], template: np.ndarray, label: str, progress: bool = True,
                 **options) -> dict:
    """Every entry's row (file_row) under a progress bar, and set_means: {"rows", "means",
    "counts": {scored, failed, skipped}, "seconds"}."""
    t0 = time.perf_counter()
    rows = []
    with Progress(len(entries), label, enabled=progress) as bar:
        for entry in entries:
            rows.append(file_row(riggers, entry, template, **options))
            bar.advance()
    counts = {s: sum(r["status"] == s for r in rows) for s in ("scored", "failed", "skipped")}
    return {"rows": rows, "means": set_means(rows), "counts": counts, "seconds": time.perf_counter() - t0}


def load_riggers(models: Path | None, threads: int | None, geometry: dict | None = None) -> tuple[dict, list[str]]:
    """({"gsdiff": Rigger, "regression": Rigger or None}, notes); geometry: Rigger's steps after
    learning to turn off, as its keyword arguments ({"neck": False, ...}; all on by default)."""
    geometry = geometry or {}
    gsdiff = Rigger.from_pretrained(models, threads=threads, **geometry)
    try:
        return {"gsdiff": gsdiff, "regression": Rigger.from_pretrained(models, joints="regression", **geometry)}, []
    except DriveError as exc:
        return {"gsdiff": gsdiff, "regression": None}, [f"{_error(exc)}: the regression baseline is not run"]


def run_real(models: str | Path | None = None, rigged: str | Path | None = None, real: str | Path | None = None,
             split: str = "val", categories=CATEGORIES, limit: int = 0, steps: int | None = None, seed: int = 0,
             tolerance: float = JOINT_TOLERANCE, threads: int | None = None, n_splats: int = 100_000,
             skin_points: int = SKIN_POINTS, progress: bool = True, template_seeds=None,
             observe: Callable | None = None, geometry: dict | None = None) -> dict:
    """Score the files of a `rigged` folder and/or the `split` of the index under `real`:
    {"models", "template_seeds", "tolerance", "splats", "skin_points", "notes", "rigged": set or
    None, "real": set or None}; a set is evaluate_set's dict plus "source" (and "split",
    "categories"). geometry: see load_riggers."""
    bad = set(categories) - set(CATEGORIES)
    if bad:
        raise DriveError(f"unknown categories {', '.join(sorted(bad))}: use {', '.join(CATEGORIES)}")
    models = Path(models) if models else default_model_dir()
    riggers, notes = load_riggers(models, threads, geometry)
    template_seeds = tuple(TEMPLATE_SEEDS if template_seeds is None else template_seeds)
    template = template_body(template_seeds)
    options = dict(n_splats=n_splats, steps=steps, seed=seed, tolerance=tolerance, skin_points=skin_points,
                   observe=observe)
    report = {"models": str(models), "template_seeds": list(template_seeds), "tolerance": tolerance,
              "splats": n_splats, "skin_points": skin_points, "steps": steps, "seed": seed, "notes": notes,
              **riggers["gsdiff"].geometry(), "rigged": None, "real": None}
    if rigged is not None:
        report["rigged"] = {"source": str(rigged), **evaluate_set(riggers, folder_entries(Path(rigged)), template,
                                                                  "rigged files", progress, **options)}
    if real is not None:
        entries = index_entries(Path(real), split, tuple(categories), limit)
        report["real"] = {"source": str(real), "split": split, "categories": list(categories),
                          **evaluate_set(riggers, entries, template, f"real characters ({split})", progress,
                                         **options)}
    return report


# ----------------------------------------------------------------------------- the table
WIDTH = 6
#: (header, key, kind) of a predictor's columns; the template's joint count (25) is not shown.
PREDICTOR_COLUMNS = (("bIoU", "body_iou", "pct"), ("MJE", "body_mje", "pct"), ("aIoU", "all_iou", "pct"),
                     ("n", "joints", "count"), ("in%", "inside", "pct"))
LEGEND = ("bIoU: body-joint IoU at {tol:g}% of H; MJE: body mean joint error (same-named joints) in % of H; "
          "aIoU: all-joint IoU; n: predicted joints (ref: the file's); in%: predicted core body joints inside "
          "the character (>= {hits} of 14 rays meet a splat within {radius:g}% H before {reach:g}% H); "
          "GSDiff and regression: full rig, orientation detected; template: mean synthetic T-pose body "
          "skeleton stretched over the bounding box, orientation GIVEN (+Y up, +Z facing); shape: "
          "`--joints shape`, joints along the shape, for nonhuman files; skin L1 with the "
          "reference skeleton and orientation given, learned (SkinNet; S_init for a skeleton with no body joint "
          "names) and nearest bone, over {skin} Gaussians; "
          "turns: orientation right under k of the 24 axis-aligned turns; all values in %, except n, L1, turns")


def _cell(value, kind: str) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return f"{'-':>{WIDTH}}"
    if kind == "pct":
        return f"{100 * value:>{WIDTH}.1f}"
    if kind == "l1":
        return f"{value:>{WIDTH}.3f}"
    return f"{value:>{WIDTH}.0f}" if float(value).is_integer() else f"{value:>{WIDTH}.1f}"


def _columns(regression: bool) -> list[tuple[str, str, str, str]]:
    """(group, header, key path, kind) of every figure column."""
    keys = [k for k, _ in PREDICTORS if k != "regression" or regression]
    cols = [("", "ref", "reference_joints", "count")]
    for key in keys:
        cols += [(key, h, f"{key}.{k}", kind) for h, k, kind in PREDICTOR_COLUMNS
                 if (key != "template" or k != "joints") and (key != "shape" or k in ("all_iou", "joints"))]
    return cols + [("skin", "learn", "skin.learned", "l1"), ("skin", "near", "skin.nearest", "l1"),
                   ("", "turns", "turns_ok", "count")]


def _row_values(row: dict) -> dict:
    """A scored file row in summary's shape (one file's 'means')."""
    return {"reference_joints": row["reference_joints"], "turns_ok": row["orientation"]["turns_ok"],
            "skin": row["skin"], **{k: _flat(row["methods"].get(k)) for k, _ in PREDICTORS}}


def _value(figures: dict, path: str):
    head, _, tail = path.partition(".")
    part = figures.get(head)
    if not tail:
        return part
    if part is None:
        return None
    part = part.get(tail)
    return part["l1"] if isinstance(part, dict) else part


def _line(label: str, figures: dict, cols, name_width: int) -> str:
    return f"{label:<{name_width}} " + "".join(_cell(_value(figures, path), kind) for _, _, path, kind in cols)


def _headers(cols, name_width: int) -> list[str]:
    titles = {"gsdiff": "GSDiff", "regression": "regression", "template": "template, axes given", "shape": "shape",
              "skin": "skin L1"}
    head, i = " " * (name_width + 1), 0
    while i < len(cols):
        group = cols[i][0]
        span = sum(1 for c in cols[i:] if c[0] == group) if group else 1
        width = span * WIDTH
        head += f"{' ' + titles[group] + ' ':-^{width - 1}} "[:width] if group else " " * width
        i += span
    return [head.rstrip(), f"{'file':<{name_width}} " + "".join(f"{h:>{WIDTH}}" for _, h, _, _ in cols)]


def _short(name: str, width: int) -> str:
    stem = Path(name).name
    return stem if len(stem) <= width else stem[:width - 1] + "~"


def format_set(title: str, result: dict, report: dict) -> list[str]:
    """One table: files grouped by category with each category's mean, then the humanoid and
    overall means; skipped and failed files as rows with their reason."""
    regression = any(r.get("methods", {}).get("regression") for r in result["rows"])
    cols, width = _columns(regression), 44
    c = result["counts"]
    lines = [f"{title}: {c['scored']} scored, {c['failed']} failed, {c['skipped']} skipped, {report['splats']} "
             f"Gaussians each, {result['seconds']:.0f} s",
             LEGEND.format(tol=100 * report["tolerance"], hits=INSIDE_MIN_HITS, radius=100 * INSIDE_RADIUS,
                           reach=100 * INSIDE_REACH, skin=report["skin_points"] or "all")]
    lines += _headers(cols, width)
    for category, means in result["means"]["categories"].items():
        lines.append(f"{category}")
        for row in (r for r in result["rows"] if r["category"] == category):
            label = "  " + _short(row["file"], width - 2)
            if row["status"] == "scored":
                lines.append(_line(label, _row_values(row), cols, width))
            else:
                lines.append(f"{label:<{width}} {row['status'].upper()}: {row.get('skip') or row['error']}")
        lines.append(_line(f"  mean {category} ({means['files']})", means, cols, width))
    humanoid = [k for k in result["means"]["categories"] if k in HUMANOID_CATEGORIES]
    if humanoid:
        lines.append(_line(f"mean humanoid ({' + '.join(humanoid)}, {result['means']['humanoid']['files']})",
                           result["means"]["humanoid"], cols, width))
    lines.append(_line(f"mean all ({result['means']['all']['files']})", result["means"]["all"], cols, width))
    return lines


def format_real(report: dict) -> list[str]:
    """The tables of run_real's report, one per set."""
    lines = [f"models {report['models']}; template from synthetic T-pose characters, seeds "
             f"{', '.join(map(str, report['template_seeds']))}"] + [f"note: {n}" for n in report["notes"]]
    if report["rigged"]:
        lines += [""] + format_set(f"Rigged files in {report['rigged']['source']}", report["rigged"], report)
    if report["real"]:
        r = report["real"]
        lines += [""] + format_set(f"Real characters in {r['source']}, {r['split']} split "
                                   f"({', '.join(r['categories'])})", r, report)
    return lines

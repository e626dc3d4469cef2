"""`drive eval PRED REF`: score predicted rigs against reference rigs (drive_core.metrics).

PRED and REF are two rig files (NAME.rig.json) or two folders of them, paired by file name;
files found on one side only are reported. The table has one row per pair and their mean
(over the pairs where a figure is defined), body and all-joint columns and the skinning
columns; --json also writes every figure (the "secondary" subset included) and the mean:
{"pred", "ref", "tolerance", "pairs": [{"name", "pred", "ref", **evaluate_rigs(...)}],
"mean": mean_scores(...), "missing_in_pred": [file names], "missing_in_ref": [file names]},
with null where a figure is undefined (NaN).

`drive eval --models DIR --data DATASET [--split test] [--limit N] [--steps K]`: the rigger's
benchmark instead (drive_core.evaluation.benchmark): GSDiff, the regression and no-kNN baselines
and three skinning methods on a dataset split.

`drive eval --real ROOT [--split val] [--categories realistic,stylised,nonhuman] [--limit N]` and
`drive eval --rigged DIR`: the rigger on real rigged characters (drive_core.evaluation.real): the
files of one split of ROOT/index.json, or every .glb/.gltf/.vrm file of DIR, one table per set
grouped by category, GSDiff beside the regression baseline and the template and nearest-bone
floors. --json writes the whole report ({"synthetic": ..., "real_characters": {"rigged": ...,
"real": ...}}, every per-file row included). PRED/REF and the benchmark options exclude each other.

`--sheet OUT.png` (PRED REF, --real, --rigged) also writes a contact sheet of the predicted and
reference skeletons, front and side, worst character first, and OUT.html with the same tiles and
each file's figures (drive_core.evaluation.sheet). With PRED REF the splats are the rigs' source
file (the rig's "source" name) looked up in --sources DIR, else beside PRED, else beside REF;
without one a character's tiles show its skeletons alone.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from drive_core.errors import DriveError, DriveFormatError
from drive_core.atomic import write_atomic
from drive_core.metrics import JOINT_TOLERANCE, SUBSETS, evaluate_rigs
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, read_rig

RIG_SUFFIX = ".rig.json"
#: (header, key, scale) of each skeleton column, per subset shown.
SKELETON_COLUMNS = (("IoU", "iou", 100), ("P", "precision", 100), ("R", "recall", 100),
                    ("J2J", "cd_j2j", 100), ("J2B", "cd_j2b", 100), ("B2B", "cd_b2b", 100))
SKIN_COLUMNS = (("P", "precision", 100), ("R", "recall", 100), ("L1", "l1", 1))
TABLE_SUBSETS = ("body", "all")
WIDTH = 7


def _stem(path: Path) -> str:
    return path.name[: -len(RIG_SUFFIX)] if path.name.endswith(RIG_SUFFIX) else path.stem


def find_pairs(pred: Path, ref: Path) -> tuple[list[tuple[str, Path, Path]], list[str], list[str]]:
    """(name, pred file, ref file) pairs, then the file names missing in PRED and in REF."""
    for path in (pred, ref):
        if not path.exists():
            raise DriveFormatError(path, "no such file or folder")
    if pred.is_dir() != ref.is_dir():
        raise DriveError(f"{pred} and {ref}: give two rig files or two folders of rig files")
    if not pred.is_dir():
        return [(_stem(pred), pred, ref)], [], []
    preds = {f.name: f for f in pred.glob(f"*{RIG_SUFFIX}")}
    refs = {f.name: f for f in ref.glob(f"*{RIG_SUFFIX}")}
    common = sorted(preds.keys() & refs.keys())
    if not common:
        raise DriveError(f"{pred} and {ref} have no rig files (*{RIG_SUFFIX}) of the same name "
                         f"({len(preds)} and {len(refs)} rig files)")
    pairs = [(_stem(preds[name]), preds[name], refs[name]) for name in common]
    return pairs, sorted(refs.keys() - preds.keys()), sorted(preds.keys() - refs.keys())


def _mean(values) -> float:
    defined = [v for v in values if not math.isnan(v)]
    return math.fsum(defined) / len(defined) if defined else math.nan


def mean_scores(results: list[dict]) -> dict:
    """Mean of every float figure over the pairs where it is defined: {subset: {key: mean}},
    "skin": {key: mean} over the pairs with skin, "pairs" and "skin_pairs" counts."""
    out: dict = {"pairs": len(results)}
    for subset in SUBSETS:
        keys = [k for k, v in results[0][subset].items() if isinstance(v, float)]
        out[subset] = {k: _mean(r[subset][k] for r in results) for k in keys}
    skinned = [r["skin"] for r in results if r["skin"] is not None]
    out["skin"] = {k: _mean(s[k] for s in skinned) for _, k, _ in SKIN_COLUMNS}
    out["skin_pairs"] = len(skinned)
    return out


def _cell(value: float, scale: float) -> str:
    return f"{'-' if math.isnan(value) else f'{scale * value:.2f}':>{WIDTH}}"


def format_table(rows: list[tuple[str, dict]]) -> list[str]:
    """Lines of the table: rows are (label, {subset: {key: value}, "skin": {key: value} or None})."""
    name_width = max(4, *(len(label) for label, _ in rows))
    group = len(SKELETON_COLUMNS) * WIDTH

    def title(text: str, width: int) -> str:
        return f"{' ' + text + ' ':-^{width - 1}} "

    head = " " * (name_width + 1) + "".join(title(s, group) for s in TABLE_SUBSETS) + title(
        "skin", len(SKIN_COLUMNS) * WIDTH)
    columns = f"{'name':<{name_width}} " + "".join(
        f"{h:>{WIDTH}}" for _ in TABLE_SUBSETS for h, _, _ in SKELETON_COLUMNS) + "".join(
        f"{h:>{WIDTH}}" for h, _, _ in SKIN_COLUMNS)
    lines = [head.rstrip(), columns]
    for label, scores in rows:
        skin = scores["skin"] or {}
        cells = [_cell(scores[s][k], scale) for s in TABLE_SUBSETS for _, k, scale in SKELETON_COLUMNS]
        cells += [_cell(skin.get(k, math.nan), scale) for _, k, scale in SKIN_COLUMNS]
        lines.append(f"{label:<{name_width}} " + "".join(cells))
    return lines


def _json_ready(value):
    """`value` with NaN turned into None, so the JSON is strict."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


BENCHMARK_OPTIONS = ("models", "data", "rigged", "real")


def _categories(text: str) -> tuple[str, ...]:
    from drive_core.evaluation.real import CATEGORIES

    chosen = tuple(c.strip() for c in text.split(",") if c.strip())
    unknown = sorted(set(chosen) - set(CATEGORIES))
    if unknown or not chosen:
        raise DriveError(f"--categories takes a comma-separated list of {', '.join(CATEGORIES)}, got {text!r}")
    return chosen


def _check_benchmark_options(args) -> None:
    if args.height is not None:
        raise DriveError("--height is for scoring PRED against REF; the benchmark takes heights from the references")
    if args.limit < 0 or (args.steps is not None and args.steps < 1) or args.splats < 16 or args.skin_points < 0:
        raise DriveError("--limit and --skin-points must be at least 0, --steps at least 1 and --splats at least 16")
    if args.data is None and args.rigged is None and args.real is None:
        raise DriveError("the benchmark needs --data DATASET, --real ROOT and/or --rigged DIR")
    if args.sources is not None:
        raise DriveError("--sources is for PRED REF (the benchmark samples the splats of each rigged file)")
    if args.sheet is not None and args.rigged is None and args.real is None:
        raise DriveError("--sheet draws real characters: give --real ROOT and/or --rigged DIR (or PRED REF)")


def benchmark_sheet_entries(real_report: dict, tiles: dict) -> list:
    """SheetEntry of every scored file of run_real's report with tiles (name -> tiles)."""
    from drive_core.evaluation.sheet import SheetEntry

    entries = []
    for key in ("rigged", "real"):
        for row in (real_report[key] or {}).get("rows", []):
            if row["status"] != "scored" or row["file"] not in tiles:
                continue
            gsdiff = row["methods"]["gsdiff"]
            entries.append(SheetEntry(row["file"], tiles[row["file"]], {
                "body_mje": gsdiff["body_mje"], "body_iou": gsdiff["body"]["iou"], "all_iou": gsdiff["all"]["iou"],
                "joints": gsdiff["joints"], "reference_joints": row["reference_joints"]}))
    return entries


def _write_sheet(path: str, entries: list) -> None:
    from drive_core.evaluation.sheet import write_sheet

    png, page = write_sheet(path, entries, "drive eval: predicted and reference skeletons")
    print(f"wrote {png} and {page} ({len(entries)} characters, worst first)")


#: Rigger's geometry steps after learning (GEOMETRY_STEPS but the pull inside, which only the
#: real files take: --no-pull-inside) -> the flag that turns each off and its help.
GEOMETRY_FLAGS = {
    "symmetric": ("no-symmetry", "leave nearly mirrored left/right body joints as the model puts them "
                                 "(drive_core/rigging/symmetry.py)"),
    "fingertips": ("no-fingertips", "leave the hand tips where the model puts them, not at the ends of the hands "
                                    "(drive_core/rigging/tips.py)"),
    "neck": ("no-neck", "leave the head and neck joints where the model puts them, not lowered onto the "
                        "character's neck (drive_core/rigging/neck.py)"),
    "wrists": ("no-wrists", "leave the wrists and elbows where the model puts them, not slid along the arms to "
                            "the arms' narrowest slice (drive_core/rigging/wrist.py)"),
    "knees": ("no-knees", "leave the knees where the model puts them, not centred across the legs "
                          "(drive_core/rigging/knees.py)"),
}


def cmd_benchmark(args) -> int:
    from drive_core.evaluation.benchmark import format_report, run_benchmark, write_report
    from drive_core.evaluation.real import format_real, run_real

    _check_benchmark_options(args)
    categories = _categories(args.categories)
    report = {"format": "drive-rig-benchmark", "version": 2, "synthetic": None, "real_characters": None}
    geometry = {step: not getattr(args, f"no_{step}") for step in GEOMETRY_FLAGS}
    if args.data is not None:
        report.update(run_benchmark(models=args.models, data=args.data, split=args.split or "test", limit=args.limit,
                                    steps=args.steps, seed=args.seed, tolerance=args.tolerance, threads=args.threads,
                                    geometry=geometry))
        for line in format_report(report):
            print(line)
    if args.rigged is not None or args.real is not None:
        collector = None
        if args.sheet is not None:
            from drive_core.evaluation.sheet import TileCollector

            collector = TileCollector()
        report["real_characters"] = run_real(
            models=args.models, rigged=args.rigged, real=args.real, split=args.split or "val", categories=categories,
            limit=args.limit, steps=args.steps, seed=args.seed, tolerance=args.tolerance, threads=args.threads,
            n_splats=args.splats, skin_points=args.skin_points, observe=collector.observe if collector else None,
            geometry={**geometry, "pull_inside": not args.no_pull_inside})
        for line in format_real(report["real_characters"]):
            print(line)
        if collector is not None:
            _write_sheet(args.sheet, benchmark_sheet_entries(report["real_characters"], collector.tiles))
    if args.json:
        write_report(args.json, report)
        print(f"wrote {args.json}")
    return 0


def cmd_eval(args) -> int:
    benchmark = any(getattr(args, k) is not None for k in BENCHMARK_OPTIONS)
    if benchmark and (args.pred or args.ref):
        raise DriveError("give PRED and REF, or the benchmark options (--models, --data, --real, --rigged), not both")
    if benchmark:
        return cmd_benchmark(args)
    if not (args.pred and args.ref):
        raise DriveError("give PRED and REF rig files or folders, or --data DATASET (and --models DIR) to benchmark "
                         "the rigger")
    if args.sources is not None and args.sheet is None:
        raise DriveError("--sources is where --sheet finds the splats: give --sheet OUT.png too")
    pred, ref = Path(args.pred), Path(args.ref)
    pairs, missing_pred, missing_ref = find_pairs(pred, ref)
    results, sheet = [], []
    for name, pred_file, ref_file in pairs:
        pred_rig, ref_rig = read_rig(pred_file), read_rig(ref_file)
        scores = evaluate_rigs(pred_rig, ref_rig, tolerance=args.tolerance, height=args.height)
        results.append({"name": name, "pred": str(pred_file), "ref": str(ref_file), **scores})
        if args.sheet is not None:
            sheet.append(pair_sheet_entry(name, pred_rig, ref_rig, scores,
                                          _source_folders(args.sources, pred_file, ref_file)))
    mean = mean_scores(results)
    print(f"{len(results)} pair(s), tolerance {args.tolerance:g} of the height. IoU, P(recision), R(ecall) in %; "
          "CD-J2J/J2B/B2B in % of the character height; skin L1 per point (0 to 2)")
    for line in format_table([(r["name"], r) for r in results] + [("mean", mean)]):
        print(line)
    for r in results:
        if r["skin_note"]:
            print(f"{r['name']}: {r['skin_note']}")
    for side, names in ((pred, missing_pred), (ref, missing_ref)):
        if names:
            print(f"missing in {side} ({len(names)}): {', '.join(names)}")
    if args.json:
        doc = {"pred": str(pred), "ref": str(ref), "tolerance": args.tolerance, "pairs": results, "mean": mean,
               "missing_in_pred": missing_pred, "missing_in_ref": missing_ref}
        write_atomic(args.json, [json.dumps(_json_ready(doc), indent=1, allow_nan=False).encode("utf-8")])
        print(f"wrote {args.json}")
    if args.sheet is not None:
        _write_sheet(args.sheet, sheet)
    return 0


def _source_folders(sources: str | None, pred_file: Path, ref_file: Path) -> list[Path]:
    return [Path(sources)] if sources is not None else [pred_file.parent, ref_file.parent]


def splat_source(pred: Rig, ref: Rig, folders: list[Path]) -> tuple[Gaussians | None, str]:
    """(the Gaussians of the rigs' source file found in `folders`, or None, and a note saying
    why not)."""
    from drive_core.commands.rig import load_input

    names = [n for n in dict.fromkeys((pred.source, ref.source)) if n]
    if not names:
        return None, "the rigs name no source file"
    for folder in folders:
        for name in names:
            path = folder / Path(name).name
            if path.is_file():
                try:
                    return load_input(str(path))[0], ""
                except DriveError as exc:
                    return None, f"splats not read: {exc}"
    return None, f"{names[0]} not found in {', '.join(str(f) for f in dict.fromkeys(folders))}"


def pair_sheet_entry(name: str, pred: Rig, ref: Rig, scores: dict, folders: list[Path]):
    """The contact sheet's entry of one PRED/REF pair (tiles over its source splats when found)."""
    from drive_core.evaluation.real import mean_joint_error
    from drive_core.evaluation.sheet import SheetEntry, character_tiles

    gaussians, note = splat_source(pred, ref, folders)
    figures = {"body_mje": mean_joint_error(pred.skeleton, ref.skeleton, scores["height"]),
               "body_iou": scores["body"]["iou"], "all_iou": scores["all"]["iou"], "joints": len(pred.skeleton),
               "reference_joints": len(ref.skeleton)}
    return SheetEntry(name, character_tiles(gaussians, pred.skeleton, ref.skeleton), figures, note)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="score predicted rigs against reference rigs (skeleton and skinning metrics), "
                                    "or benchmark the rigger (--data, --real, --rigged)")
    p.add_argument("pred", nargs="?", help="predicted rig file (NAME.rig.json) or a folder of them")
    p.add_argument("ref", nargs="?", help="reference rig file or folder; folders pair files by name")
    p.add_argument("--tolerance", type=float, default=JOINT_TOLERANCE,
                   help=f"joint matching tolerance as a fraction of the height (default {JOINT_TOLERANCE})")
    p.add_argument("--height", type=float, default=None,
                   help="character height in file units (default: the reference's +Y extent, "
                        "of its skin points, else of its joints)")
    p.add_argument("--json", metavar="OUT.json", help="also write every figure to this JSON file")
    p.add_argument("--sheet", metavar="OUT.png",
                   help="also draw a contact sheet: predicted (red) and reference (white) skeletons over each "
                        "character's splats, front and side, worst first by body MJE then IoU; and OUT.html with "
                        "the tiles and each file's figures (PRED REF, --real, --rigged)")
    p.add_argument("--sources", metavar="DIR", help="PRED REF with --sheet: the folder of the rigs' splat or mesh "
                                                    "files (default: beside PRED, then beside REF)")
    b = p.add_argument_group("benchmark (instead of PRED REF)")
    b.add_argument("--models", metavar="DIR", help="models folder (body.pt, ..., baselines/); default: the shipped "
                                                   "models")
    b.add_argument("--data", metavar="DATASET", help="dataset directory: score the rigger on one of its splits")
    b.add_argument("--split", default=None, choices=("train", "val", "test"),
                   help="split of --data (default test) or of --real (default val)")
    b.add_argument("--limit", type=int, default=0, metavar="N",
                   help="first N characters of the --data split, or N files per category of --real (0: all)")
    b.add_argument("--steps", type=int, help="diffusion sampling steps of every model (default: the rigger's, "
                                             "4 for the body and for hair and cloth)")
    b.add_argument("--rigged", metavar="DIR", help="folder of rigged .glb/.gltf/.vrm files: rig and score each")
    b.add_argument("--real", metavar="ROOT", help="real-character set with an index.json (drive dataset fetch-real): "
                                                  "rig and score the files of one split")
    b.add_argument("--categories", default="realistic,stylised,nonhuman",
                   help="categories of --real, comma-separated (default realistic,stylised,nonhuman)")
    b.add_argument("--skin-points", type=int, default=20_000, metavar="N",
                   help="Gaussians of each real file scored for skinning, a fixed random subset (default 20000, "
                        "0: all)")
    b.add_argument("--splats", type=int, default=100_000, help="Gaussians sampled on each rigged file (default 100000)")
    b.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    b.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    b.add_argument("--no-pull-inside", action="store_true",
                   help="real files: score body joints as the model puts them (no pull into the character)")
    for step, (flag, what) in GEOMETRY_FLAGS.items():
        b.add_argument(f"--{flag}", dest=f"no_{step}", action="store_true", help=what)
    p.set_defaults(func=cmd_eval)

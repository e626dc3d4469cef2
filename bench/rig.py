"""Rigger benchmark. Prints JSON:

* wall time and peak memory of `Rigger.rig` on synthetic characters
  (drive_core.data.synthetic.generate_character) of 20k, 100k and 500k Gaussians, split by stage
  (orientation, views, sampling, encoders, body joints, other joints, bones, skinning of every
  Gaussian): the median of --repeats runs after one warm-up rig of a small character (GL context,
  lazy torch set-up), which is reported apart. The character is generated here and saved as a
  PLY; each size is rigged in its own process that loads it, so its peak RSS
  (resource.getrusage ru_maxrss) is its own: `input_rss_mb` is the peak before rigging
  (imports, models and the character loaded, warm-up done), `peak_rss_mb` the peak after and
  `rig_rss_mb` their difference. Model loading (`Rigger.from_pretrained`) is timed separately.
* the sampling-steps vs accuracy trade-off: for each of --steps-list on the first --rows
  characters of the test split of --data (the packed rows, canonical frame, height 1),
  GSDiff's body CD-J2J and IoU and all-joint IoU (drive_core.evaluation.benchmark, tolerance
  JOINT_TOLERANCE of the height) and the seconds per character of `Rigger.predict_canonical`
  (encoders, body and other joints, bones; no view rendering, point sampling or skinning).

    .venv/bin/python bench/rig.py [--models DIR] [--threads 2] [--sizes 20000 100000 500000] [--repeats 3]
                                  [--data data/anime2400] [--rows 16] [--steps-list 1 2 5 10 25]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO / "data" / "anime2400"


def _rss_mb() -> float:
    """Peak resident set size of this process so far, MiB (ru_maxrss is KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker(path: str, models: str | None, threads: int, repeats: int, seed: int) -> dict:
    """Time and measure rigging the character in the splat file `path` (runs in its own process)."""
    import torch

    torch.set_num_threads(threads)
    from drive_core.data.synthetic import generate_character
    from drive_core.io import load_gaussians
    from drive_core.rigging.rigger import DEFAULT_STEPS, Rigger

    t0 = time.perf_counter()
    rigger = Rigger.from_pretrained(models, threads=threads)
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    rigger.rig(generate_character(seed + 1, 2000).gaussians)
    warmup_s = time.perf_counter() - t0
    g = load_gaussians(path)
    input_rss = _rss_mb()
    totals, stages = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = rigger.rig(g, seed=seed)  # each model's default steps, as `drive rig` runs
        totals.append(time.perf_counter() - t0)
        stages.append(result.timings)
    names = list(stages[0])
    return {
        "gaussians": len(g), "repeats": repeats, "steps": dict(DEFAULT_STEPS), "model_load_s": load_s, "warmup_rig_s": warmup_s,
        "total_s": float(np.median(totals)),
        "stages_s": {k: float(np.median([s.get(k, 0.0) for s in stages])) for k in names},
        "joints": len(result.rig.skeleton), "input_rss_mb": input_rss, "peak_rss_mb": _rss_mb(),
        "rig_rss_mb": _rss_mb() - input_rss,
    }


def run_size(n_splats: int, args) -> dict:
    from drive_core.data.synthetic import generate_character
    from drive_core.io import save_gaussians

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"synthetic_{n_splats}.ply"
        save_gaussians(path, generate_character(args.seed, n_splats).gaussians)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(path), "--threads", str(args.threads),
               "--repeats", str(args.repeats), "--seed", str(args.seed)]
        if args.models:
            cmd += ["--models", args.models]
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return {"gaussians": n_splats, "error": proc.stderr.strip().splitlines()[-1:] or [f"exit {proc.returncode}"]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def steps_tradeoff(args) -> dict:
    """Accuracy and time per character of GSDiff for each number of sampling steps."""
    import torch

    torch.set_num_threads(args.threads)
    from drive_core.metrics import JOINT_TOLERANCE
    from drive_core.evaluation.benchmark import body_subsets, row_inputs, row_skeleton, skeleton_figures
    from drive_core.rigging.rigger import Rigger
    from drive_core.training.trainset import load_trainset

    data = Path(args.data)
    if not (data / "manifest.json").exists():
        return {"data": str(data), "skipped": "no dataset manifest here"}
    rigger = Rigger.from_pretrained(args.models, threads=args.threads)
    ts = load_trainset(data, progress=False)
    rows = ts.indices("test")[:args.rows]
    refs = [row_skeleton(ts.arrays, int(r)) for r in rows]
    inputs = [row_inputs(ts.arrays, int(r)) for r in rows]
    rigger.predict_canonical(inputs[0], 1, args.seed)  # warm-up
    out = []
    for steps in args.steps_list:
        body_cd, body_iou, all_iou, seconds = [], [], [], []
        for ref, inp in zip(refs, inputs):
            t0 = time.perf_counter()
            pred, _ = rigger.predict_canonical(inp, steps, args.seed)
            seconds.append(time.perf_counter() - t0)
            pb, rb = body_subsets(pred, ref)
            body = skeleton_figures(pb, rb, 1.0, JOINT_TOLERANCE)
            body_cd.append(body["cd_j2j"])
            body_iou.append(body["iou"])
            all_iou.append(skeleton_figures(pred, ref, 1.0, JOINT_TOLERANCE)["iou"])
        entry = {"steps": steps, "body_cd_j2j": float(np.nanmean(body_cd)), "body_iou": float(np.nanmean(body_iou)),
                 "all_iou": float(np.nanmean(all_iou)), "seconds_per_character": float(np.mean(seconds))}
        print(json.dumps(entry), flush=True)
        out.append(entry)
    return {"data": str(data), "split": "test", "rows": len(rows), "tolerance": JOINT_TOLERANCE,
            "units": "cd_j2j in units of the character height; iou in [0, 1]", "results": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", help="models folder (default: the shipped models)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--sizes", type=int, nargs="*", default=[20_000, 100_000, 500_000])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--data", default=str(DEFAULT_DATA), help="dataset for the steps trade-off")
    parser.add_argument("--rows", type=int, default=16, help="test characters in the steps trade-off")
    parser.add_argument("--steps-list", type=int, nargs="*", default=[1, 2, 5, 10, 25])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.models, args.threads, args.repeats, args.seed)))
        return

    import torch

    result = {"machine": platform.machine(), "processor": platform.processor(), "python": platform.python_version(),
              "torch": torch.__version__, "threads": args.threads, "models": args.models or "shipped", "sizes": []}
    for n in args.sizes:
        result["sizes"].append(run_size(n, args))
        print(json.dumps(result["sizes"][-1]), flush=True)
    loads = [s["model_load_s"] for s in result["sizes"] if "model_load_s" in s]
    result["model_load_s"] = float(np.median(loads)) if loads else None
    result["steps_tradeoff"] = steps_tradeoff(args)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

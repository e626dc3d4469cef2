"""Rigger benchmark. Prints JSON:

* wall time and peak memory of `Rigger.rig` on synthetic characters
  (drive_core.data.synthetic.generate_character) of 20k, 100k and 500k Gaussians, split by stage
  (orientation, views, sampling, encoders, body joints, other joints, bones, skinning of every
  Gaussian): the median of --repeats runs after one warm-up rig of a small character (GL context,
  lazy torch set-up), which is reported apart. `cpu_s` and `stages_cpu_s` are the process's CPU
  seconds (all its threads, the GL driver's included) over the same rigs: on a machine shared with
  other jobs they vary far less than the wall times, most of all at --threads 1. The character is generated here and saved as a
  PLY; each size is rigged in its own process that loads it, so its peak RSS
  (resource.getrusage ru_maxrss) is its own: `input_rss_mb` is the peak before rigging
  (imports, models and the character loaded, warm-up done), `peak_rss_mb` the peak after and
  `rig_rss_mb` their difference. Model loading (`Rigger.from_pretrained`) is timed separately.
  With --against REV the same file is also rigged by the code of git revision REV (exported to a
  temporary folder, its own shipped models, run by this file's worker): both workers load and
  warm up, then rig in turn, one rig each, --repeats times, so that a shared machine's load
  falls on both alike; the revision's figures are under "against", and the load average
  (os.getloadavg) before and after is reported.
* the sampling-steps vs accuracy trade-off: for each of --steps-list on the first --rows
  characters of the test split of --data (the packed rows, canonical frame, height 1),
  GSDiff's body CD-J2J and IoU and all-joint IoU (drive_core.evaluation.benchmark, tolerance
  JOINT_TOLERANCE of the height) and the seconds per character of `Rigger.predict_canonical`
  (encoders, body and other joints, bones; no view rendering, point sampling or skinning).

    .venv/bin/python bench/rig.py [--models DIR] [--threads 2] [--sizes 20000 100000 500000] [--repeats 3]
                                  [--data data/anime2400] [--rows 16] [--steps-list 1 2 5 10 25] [--against REV]
"""

from __future__ import annotations

import argparse
import json
import os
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


def worker(path: str, models: str | None, threads: int, seed: int) -> None:
    """Rig the character in the splat file `path` in its own process: load the models and warm
    up, print one JSON line ("ready"), then rig once per line read on stdin, printing each rig's
    seconds and stage timings as a JSON line; at the end of stdin print the memory figures. Uses
    only what every revision's Rigger has, so it also runs another revision's code (--against)."""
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
    _say({"ready": True, "gaussians": len(g), "steps": dict(DEFAULT_STEPS), "model_load_s": load_s,
          "warmup_rig_s": warmup_s})
    joints = None
    for _ in sys.stdin:
        cpu = {}
        last = [time.process_time()]

        def stage_cpu(stage: str, _fraction: float) -> None:
            now = time.process_time()
            cpu[stage] = cpu.get(stage, 0.0) + now - last[0]
            last[0] = now

        t0, c0 = time.perf_counter(), time.process_time()
        result = rigger.rig(g, seed=seed, progress=stage_cpu)  # each model's default steps, as `drive rig` runs
        joints = len(result.rig.skeleton)
        _say({"total_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "stages_s": result.timings,
              "stages_cpu_s": cpu})
    _say({"joints": joints, "input_rss_mb": input_rss, "peak_rss_mb": _rss_mb(), "rig_rss_mb": _rss_mb() - input_rss})


def _say(entry: dict) -> None:
    print(json.dumps(entry), flush=True)


class _Worker:
    """A worker process (see `worker`) over one splat file, run with the code in `code` (None: the
    tree this file is in, whatever drive_core is installed)."""

    def __init__(self, path: Path, args, code: Path | None = None):
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(path), "--threads", str(args.threads),
               "--seed", str(args.seed)]
        if args.models and code is None:
            cmd += ["--models", args.models]
        env = dict(os.environ, PYTHONPATH=str(code or REPO))
        self.stderr = tempfile.TemporaryFile(mode="w+")  # not a pipe: a chatty worker cannot block on it
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.stderr,
                                     text=True, env=env, cwd=code)
        self.header = self._read()
        self.rigs: list[dict] = []

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            self.stderr.seek(0)
            err = self.stderr.read().strip().splitlines()
            raise RuntimeError(err[-1] if err else f"worker exited with {code}")
        return json.loads(line)

    def rig(self) -> None:
        self.proc.stdin.write("rig\n")
        self.proc.stdin.flush()
        self.rigs.append(self._read())

    def finish(self) -> dict:
        """The worker's figures: medians over its rigs, and its memory."""
        self.proc.stdin.close()
        tail = self._read()
        self.proc.wait()
        names = list(self.rigs[0]["stages_s"])

        def stages(key: str) -> dict:
            return {k: float(np.median([r[key].get(k, 0.0) for r in self.rigs])) for k in names}

        out = {k: v for k, v in self.header.items() if k != "ready"}
        out.update(repeats=len(self.rigs), total_s=float(np.median([r["total_s"] for r in self.rigs])),
                   totals_s=[r["total_s"] for r in self.rigs], stages_s=stages("stages_s"),
                   cpu_s=float(np.median([r["cpu_s"] for r in self.rigs])), stages_cpu_s=stages("stages_cpu_s"))
        out.update(tail)
        return out


def run_size(n_splats: int, args, against: Path | None) -> dict:
    from drive_core.data.synthetic import generate_character
    from drive_core.io import save_gaussians

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"synthetic_{n_splats}.ply"
        save_gaussians(path, generate_character(args.seed, n_splats).gaussians)
        load_before = os.getloadavg()[0]
        try:
            workers = [_Worker(path, args)] + ([_Worker(path, args, against)] if against is not None else [])
            for _ in range(args.repeats):
                for w in workers:
                    w.rig()
            results = [w.finish() for w in workers]
        except RuntimeError as exc:
            return {"gaussians": n_splats, "error": str(exc)}
    out = results[0]
    if against is not None:
        out["against"] = dict(results[1], revision=args.against)
    out["load_average"] = [load_before, os.getloadavg()[0]]
    return out


def exported_revision(revision: str, folder: Path) -> Path:
    """The files of git revision `revision` of this repository, written under `folder`."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", revision], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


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
    parser.add_argument("--against", metavar="REV",
                        help="also time git revision REV's rigger on the same files, in turn with this one")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker, args.models, args.threads, args.seed)
        return

    import torch

    from drive_core.rigging.precision import native_bfloat16, precision_mode

    result = {"machine": platform.machine(), "processor": platform.processor(), "python": platform.python_version(),
              "torch": torch.__version__, "threads": args.threads, "models": args.models or "shipped",
              "precision": {"mode": precision_mode(), "native_bfloat16": native_bfloat16()}, "sizes": []}
    with tempfile.TemporaryDirectory() as tmp:
        against = exported_revision(args.against, Path(tmp)) if args.against else None
        for n in args.sizes:
            result["sizes"].append(run_size(n, args, against))
            print(json.dumps(result["sizes"][-1]), flush=True)
    loads = [s["model_load_s"] for s in result["sizes"] if "model_load_s" in s]
    result["model_load_s"] = float(np.median(loads)) if loads else None
    result["steps_tradeoff"] = steps_tradeoff(args)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

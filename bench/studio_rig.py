"""Rigging in the studio against `drive rig` on the same file, in the same run. Prints JSON.

Each of --repeats rounds runs, one after the other:
* `drive rig FILE --threads T` in a process of its own (T: the cores this process may use, as
  the studio's rigging process): its wall time (start-up, model load and writing included) and
  the `rig_seconds` it reports (Rigger.rig alone, as bench/rig.py times it);
* the GUI scenario tests/gui_scenarios/rig_timing.py under Xvfb, in a fresh studio (fresh
  preferences and recovery folders): Predict, Re-sample --runs - 1 times, then Predict and
  Cancel in the middle of the rigger's work. Its figures: the first rig's wall time from the
  click to the rig in the document (the rigging process starting and loading the models
  included), the later rigs' (models loaded), the worst UI frame while rigging and the Cancel
  latency.

Rounds alternate the two so that a machine's changing load falls on both; the result gives the
medians over the rounds and the ratios studio / drive rig: cold (first rig against the whole
`drive rig` process) and warm (later rigs against `rig_seconds`).

    .venv/bin/python bench/studio_rig.py [FILE] [--repeats 3] [--runs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "assets" / "demo" / "demo_character.ply"
SCENARIO = REPO / "tests" / "gui_scenarios" / "rig_timing.py"
FIGURES_PREFIX = "rig_timing "


def drive_rig(path: Path, threads: int, tmp: Path) -> dict:
    """One `drive rig` process: wall seconds and its own report."""
    cmd = [sys.executable, "-m", "drive_core.cli", "rig", str(path), "-o", str(tmp / "bench.rig.json"),
           "--threads", str(threads)]
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"drive rig failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    report = json.loads(proc.stdout)
    return {"wall_s": wall, "load_s": report["load_seconds"], "rig_s": report["rig_seconds"],
            "stages_s": report["stages"]}


def studio_rig(path: Path, runs: int, tmp: Path) -> dict:
    """One run of the GUI scenario in a fresh studio: its printed figures."""
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        raise SystemExit("xvfb-run is not on PATH (apt-get install xvfb xauth)")
    env = dict(os.environ, PYTHONPATH=str(REPO), DRIVE_STUDIO_CONFIG_DIR=str(tmp / "config"),
               DRIVE_STUDIO_STATE_DIR=str(tmp / "state"))
    cmd = [xvfb, "-a", "-s", "-screen 0 1280x720x24", sys.executable, str(SCENARIO), str(tmp / "out"), str(path),
           "--runs", str(runs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    line = next((ln[ln.index(FIGURES_PREFIX):] for ln in proc.stdout.splitlines() if FIGURES_PREFIX + "{" in ln), None)
    if proc.returncode != 0 or line is None:
        raise SystemExit(f"the studio scenario failed ({proc.returncode}): {(proc.stdout + proc.stderr)[-3000:]}")
    return json.loads(line[len(FIGURES_PREFIX):])


def median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def main() -> None:
    from app.rig_worker import worker_threads

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", type=Path, nargs="?", default=DEMO)
    parser.add_argument("--repeats", type=int, default=3, help="rounds of drive rig + studio")
    parser.add_argument("--runs", type=int, default=2, help="rigs per studio round (the first one cold)")
    args = parser.parse_args()
    threads = worker_threads()
    rounds = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="drive-studio-bench-") as tmp:
            cli = drive_rig(args.file.resolve(), threads, Path(tmp))
            studio = studio_rig(args.file.resolve(), args.runs, Path(tmp))
        rounds.append({"drive_rig": cli, "studio": studio})
        print(json.dumps(rounds[-1]), flush=True)
    cli_wall = median(r["drive_rig"]["wall_s"] for r in rounds)
    cli_rig = median(r["drive_rig"]["rig_s"] for r in rounds)
    cold = median(r["studio"]["rig_s"][0] for r in rounds)
    warm = median(s for r in rounds for s in r["studio"]["rig_s"][1:])
    result = {
        "machine": platform.machine(), "cores": threads, "file": str(args.file), "repeats": args.repeats,
        "splats": rounds[0]["studio"]["splats"],
        "drive_rig_wall_s": cli_wall, "drive_rig_rig_s": cli_rig,
        "studio_first_rig_s": cold, "studio_later_rig_s": warm,
        "ratio_first_vs_drive_wall": cold / cli_wall if cold and cli_wall else None,
        "ratio_later_vs_drive_rig_s": warm / cli_rig if warm and cli_rig else None,
        "worst_frame_ms_while_rigging": median(r["studio"]["worst_frame_ms_while_rigging"] for r in rounds),
        "cancel_latency_s": median(r["studio"]["cancel_latency_s"] for r in rounds),
        "splat_renders_while_rigging": max(max(r["studio"]["splat_renders_while_rigging"]) for r in rounds),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

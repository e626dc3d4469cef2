"""The studio's frame rate with the camera moving against every splat re-rendered each frame, in
the same run. Prints JSON.

Each of --rounds rounds runs `drive-studio FILE --frames N --size W H` under Xvfb twice, one
after the other: with `--orbit PX` (the camera turns every frame: the steered level-of-detail
subset at MOTION_SCALE resolution, app/viewport.py) and with `--orbit 0` (every frame re-renders
every splat at full resolution: what a still view costs when it is redrawn). Their reported
frame rates (frames after loading, whole UI frames) and median stage times are collected; the
result gives the medians over rounds. FILE defaults to a synthetic character of --splats
Gaussians (drive_core.data.synthetic, seed 0) written as a PLY.

    .venv/bin/python bench/viewport.py [FILE] [--splats 100000] [--size 1600 900] [--frames 60]
                                       [--rounds 3] [--orbit 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
FPS_LINE = re.compile(r"(\d+) frames in ([\d.]+) s = ([\d.]+) fps; ([\d,]+) splats(?:; (.*?))?; status:")


def studio_fps(path: Path, frames: int, size: tuple[int, int], orbit: float) -> dict:
    """One `drive-studio --frames` run under Xvfb: its frame rate and median stage times (ms)."""
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        raise SystemExit("xvfb-run is not on PATH (apt-get install xvfb xauth)")
    screen = f"-screen 0 {size[0] + 64}x{size[1] + 64}x24"
    cmd = [xvfb, "-a", "-s", screen, sys.executable, "-m", "app.main", str(path), "--frames", str(frames),
           "--orbit", str(orbit), "--size", str(size[0]), str(size[1])]
    with tempfile.TemporaryDirectory() as config:  # fresh preferences: no recent files, no layout
        env = dict(os.environ, DRIVE_STUDIO_CONFIG_DIR=config)
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env, timeout=600)
    match = next((m for m in map(FPS_LINE.search, proc.stdout.splitlines()) if m), None)
    if proc.returncode != 0 or match is None:
        raise SystemExit(f"drive-studio failed ({proc.returncode}): {(proc.stdout + proc.stderr).strip()[-2000:]}")
    stages = {}
    for part in (match.group(5) or "").split(", "):
        name, _, value = part.rpartition(" ")[0].rpartition(" ")
        if name:
            stages[name] = float(value)
    return {"frames": int(match.group(1)), "seconds": float(match.group(2)), "fps": float(match.group(3)),
            "splats": int(match.group(4).replace(",", "")), "stage_ms": stages}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", nargs="?", type=Path, help="splat file (default: a synthetic character)")
    parser.add_argument("--splats", type=int, default=100_000, help="Gaussians of the synthetic character")
    parser.add_argument("--size", type=int, nargs=2, default=(1600, 900), metavar=("W", "H"), help="window size")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--orbit", type=float, default=5.0, help="drag in pixels a frame while moving")
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {"moving": [], "every_splat": []}
    with tempfile.TemporaryDirectory() as tmp:
        path = args.file
        if path is None:
            from drive_core.data.synthetic import generate_character
            from drive_core.io import save_gaussians

            path = Path(tmp) / "character.ply"
            save_gaussians(path, generate_character(0, args.splats).gaussians)
        for _ in range(args.rounds):
            runs["moving"].append(studio_fps(path, args.frames, tuple(args.size), args.orbit))
            runs["every_splat"].append(studio_fps(path, args.frames, tuple(args.size), 0.0))
            print(json.dumps({k: v[-1] for k, v in runs.items()}), flush=True)
    result = {"machine": platform.machine(), "cores": os.cpu_count(), "file": str(args.file or "synthetic"),
              "splats": runs["moving"][0]["splats"], "size": list(args.size), "rounds": args.rounds,
              "load_average": os.getloadavg(), "runs": runs}
    for name, entries in runs.items():
        result[f"{name}_fps"] = float(np.median([e["fps"] for e in entries]))
    result["ratio_moving_vs_every_splat"] = result["moving_fps"] / result["every_splat_fps"]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

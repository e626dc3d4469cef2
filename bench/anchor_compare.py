"""Our renderer against the anchor viewer (limacv/GaussianSplattingViewer, commit 2492259: the
most used Python OpenGL 3DGS viewer) on the same file, camera, resolution and frame count, the
two programs alternated ROUNDS times per size. Prints JSON: per size, each run's median frame
time, the medians over runs and their ratio (anchor / ours).

The file is the synthetic SH-3 capsule of ../shared/bench/anchors/make_ply.py (the same draws,
written with our PLY writer); the camera orbits at radius 3 about the origin in the XZ plane,
fovy 90°, znear 0.01, zfar 100, one step a frame, the first frame not counted. Ours: clear +
render + glFinish into an RGBA8 target; the anchor: its sort + upload + draw + glFinish
(gsv_driver.py). Setting up the anchor (see ../shared/bench/anchors/README.md):

    git --git-dir=<its git directory> archive 2492259 | tar -x -C /tmp/gsv
    python3 -m venv /tmp/gsvenv && /tmp/gsvenv/bin/pip install glfw PyGLM imgui PyOpenGL numpy imageio plyfile

    .venv/bin/python bench/anchor_compare.py [--sizes 50000 200000] [--rounds 3] [--frames 12]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians
from drive_core.io.ply import write_ply
from drive_core.render.camera import Camera
from drive_core.render.offscreen import OffscreenTarget, shared_headless_context
from drive_core.render.splat_renderer import SplatRenderer

ANCHORS = Path(__file__).resolve().parents[2] / "shared" / "bench" / "anchors"
_ANCHOR_TOTAL = re.compile(r"total ([0-9.]+) ms")
SETTLE_SECONDS = 2.0  # before each run, for the previous program's processes (Xvfb) to go


def capsule_cloud(n: int) -> Gaussians:
    """make_ply.py's synthetic character: a capsule 1.8 high, radius 0.25, SH degree 3, seed 0
    (the same random draws in the same order)."""
    rng = np.random.default_rng(0)
    y = rng.uniform(-0.9, 0.9, n)
    th = rng.uniform(0, 2 * np.pi, n)
    r = 0.25 * np.sqrt(rng.uniform(0, 1, n))
    means = np.stack([r * np.cos(th), y, r * np.sin(th)], 1).astype(np.float32)
    dc = ((rng.uniform(0, 1, (n, 3)) - 0.5) / 0.28209479177387814).astype(np.float32)
    rest = rng.normal(0, 0.05, (n, 45)).astype(np.float32)  # f_rest, channel-major
    opacity_logits = rng.normal(2.0, 1.0, n).astype(np.float32)
    log_scales = np.log(rng.uniform(0.004, 0.02, (n, 3))).astype(np.float32)
    quats = rng.normal(size=(n, 4)).astype(np.float32)
    sh = np.concatenate([dc[:, None, :], rest.reshape(n, 3, 15).transpose(0, 2, 1)], axis=1)
    return Gaussians(means=means, log_scales=log_scales, quats=quats, opacity_logits=opacity_logits, sh=sh)


def orbit_cameras(frames: int, width: int, height: int) -> list[Camera]:
    """gsv_driver.py's camera path: eye (3 sin a, 0, 3 cos a), a = 2π i / frames, at the origin."""
    return [Camera.looking_at((3 * math.sin(a), 0.0, 3 * math.cos(a)), (0.0, 0.0, 0.0), width, height,
                              fov_y=math.pi / 2, near=0.01, far=100.0)
            for a in (2 * math.pi * i / max(frames, 1) for i in range(frames))]


def ours_median_ms(ply: Path, frames: int, width: int, height: int) -> float:
    """Load the file, then median of clear + render + finish over the orbit, first frame dropped."""
    ctx = shared_headless_context()
    renderer = SplatRenderer(ctx)
    target = OffscreenTarget(ctx, width, height, float_color=False)
    try:
        renderer.set_gaussians(load_gaussians(ply))
        times = []
        for cam in orbit_cameras(frames, width, height):
            t0 = time.perf_counter()
            target.begin()
            renderer.render(cam)
            ctx.finish()
            times.append(1e3 * (time.perf_counter() - t0))
    finally:
        target.release()
        renderer.release()
    return float(np.median(times[1:]))


def anchor_median_ms(repo: Path, python: Path, ply: Path, frames: int, width: int, height: int,
                     scratch: Path) -> float:
    """Run gsv_driver.py under xvfb-run; its printed median total (sort + upload + draw) frame time."""
    env = dict(os.environ, OUT_PNG=str(scratch / "anchor_frame.png"))
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1920x1080x24", str(python), str(ANCHORS / "gsv_driver.py"),
           str(repo), str(ply), str(width), str(height), str(frames)]
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    match = _ANCHOR_TOTAL.search(run.stdout)
    if run.returncode != 0 or match is None:
        raise RuntimeError(f"anchor viewer failed (exit {run.returncode}): {(run.stdout + run.stderr)[-800:]}")
    return float(match.group(1))


def anchor_problem(repo: Path, python: Path) -> str | None:
    """Why the anchor cannot run here, or None."""
    if not python.exists():
        return f"no anchor venv at {python.parent.parent}"
    if not (repo / "renderer_ogl.py").exists():
        return f"no anchor checkout at {repo}"
    if not (ANCHORS / "gsv_driver.py").exists():
        return f"no {ANCHORS / 'gsv_driver.py'} (../shared is absent)"
    if shutil.which("xvfb-run") is None:
        return "xvfb-run is not installed (apt-get install xvfb)"
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[50_000, 200_000])
    parser.add_argument("--rounds", type=int, default=3, help="alternations of the two programs per size")
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    parser.add_argument("--anchor-repo", type=Path, default=Path("/tmp/gsv"))
    parser.add_argument("--anchor-venv", type=Path, default=Path("/tmp/gsvenv"))
    args = parser.parse_args()

    python = args.anchor_venv / "bin" / "python"
    problem = anchor_problem(args.anchor_repo, python)
    ctx = shared_headless_context()
    result = {"renderer": ctx.info["GL_RENDERER"], "resolution": [args.width, args.height], "frames": args.frames,
              "rounds": args.rounds, "load_average_before": list(os.getloadavg()), "sizes": []}
    if problem:
        result["anchor_skipped"] = (f"{problem}; set it up as the docstring of bench/anchor_compare.py says "
                                    "(../shared/bench/anchors/README.md); timing ours only")
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        for n in args.sizes:
            ply = scratch / f"capsule_{n}.ply"
            write_ply(ply, capsule_cloud(n))
            ours, anchor = [], []
            for round_ in range(args.rounds):
                runs = [lambda: ours.append(ours_median_ms(ply, args.frames, args.width, args.height))]
                if not problem:
                    runs.append(lambda: anchor.append(anchor_median_ms(
                        args.anchor_repo, python, ply, args.frames, args.width, args.height, scratch)))
                for run in runs[::-1] if round_ % 2 else runs:  # who goes first alternates too
                    time.sleep(SETTLE_SECONDS)
                    run()
            entry = {"splats": n, "ours_ms": ours, "ours_median_ms": float(np.median(ours))}
            if anchor:
                entry |= {"anchor_ms": anchor, "anchor_median_ms": float(np.median(anchor)),
                          "speedup": float(np.median(anchor) / np.median(ours))}
            result["sizes"].append(entry)
            print(json.dumps(entry), flush=True)
    result["load_average_after"] = list(os.getloadavg())
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

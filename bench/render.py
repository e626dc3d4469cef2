"""Renderer benchmark. Prints JSON:

* median frame time split into prepare / sort / draw while the camera orbits the demo figure
  sampled at 100k, 500k and 1M splats (1280x720), the draw chunks used (1: back to front onto
  the framebuffer; more: front to back, skipping what opaque pixels hide; see
  drive_core/render/splat_renderer.py), and the frame time with that skipping off
  (`skip_opaque=False`, every fragment blended), and with the back-to-front draw issued as one
  draw instead of splat_renderer.DRAW_PARTS flushed parts;
* GPU radix sort vs CPU argsort (read-back + argsort + upload) in the same frames;
* the GLSL prepare stage vs its numpy twin;
* ours vs the baseline method of common Python OpenGL viewers (bench/baseline_viewer.py) on the
  same splats and cameras at 640x360: the 50k-splat demo figure and, when ../shared/data is
  present, the real donut capture.

    .venv/bin/python bench/render.py [--frames 20] [--sizes 100000 500000 1000000] [--width 1280 --height 720]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

from pathlib import Path

import numpy as np

from baseline_viewer import BaselineViewer
from drive_core.data.demo_character import build_demo_gaussians
from drive_core.io import load_gaussians
from drive_core.render import splat_renderer, twin
from drive_core.render.offscreen import OffscreenTarget, shared_headless_context
from drive_core.render.splat_renderer import SplatRenderer
from drive_core.render.views import framed_camera


def orbit_cameras(g, frames: int, width: int, height: int):
    lo, hi = g.robust_bounds(trim=0.01)
    return [framed_camera(lo, hi, 360.0 * i / frames, width, height) for i in range(frames)]


def median_frame_ms(ctx, target: OffscreenTarget, draw, cameras) -> float:
    """Median wall time of clear + `draw(camera)` + finish over the cameras."""
    frames = []
    for cam in cameras:
        t0 = time.perf_counter()
        target.begin()
        draw(cam)
        ctx.finish()
        frames.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(frames))


def time_renderer(ctx, g, cameras, sort: str, float_color: bool, skip_opaque: bool = True,
                  draw_parts: int | None = None) -> tuple[dict, np.ndarray]:
    """Median stage times (synchronised per stage) and median unsynchronised frame time, and the
    image from the first camera; draw_parts: splat_renderer.DRAW_PARTS for these frames (None: as
    shipped)."""
    shipped = splat_renderer.DRAW_PARTS
    splat_renderer.DRAW_PARTS = shipped if draw_parts is None else draw_parts
    try:
        return _time_renderer(ctx, g, cameras, sort, float_color, skip_opaque)
    finally:
        splat_renderer.DRAW_PARTS = shipped


def _time_renderer(ctx, g, cameras, sort: str, float_color: bool, skip_opaque: bool) -> tuple[dict, np.ndarray]:
    cam0 = cameras[0]
    renderer = SplatRenderer(ctx, sort=sort, skip_opaque=skip_opaque)
    target = OffscreenTarget(ctx, cam0.width, cam0.height, float_color=float_color)
    renderer.set_gaussians(g)
    try:
        target.begin()
        renderer.render(cam0)  # warm-up: shader JIT, buffer allocation
        image = target.read()
        stages = []
        for cam in cameras:
            target.begin()
            stages.append(renderer.render(cam, measure=True))
        frame_ms = median_frame_ms(ctx, target, renderer.render, cameras)
    finally:
        target.release()
        renderer.release()
    return {
        "frame_ms": frame_ms,
        "prepare_ms": float(np.median([s.prepare_ms for s in stages])),
        "sort_ms": float(np.median([s.sort_ms for s in stages])),
        "draw_ms": float(np.median([s.draw_ms for s in stages])),
        "visible": int(np.median([s.visible for s in stages])),
        "chunks": int(np.median([s.chunks for s in stages])),
    }, image


def time_baseline(ctx, g, cameras) -> tuple[float, np.ndarray]:
    """Median frame time of the baseline viewer (CPU sort + per-vertex work + draw), and its
    image from the first camera."""
    cam0 = cameras[0]
    viewer = BaselineViewer(ctx, g)
    target = OffscreenTarget(ctx, cam0.width, cam0.height, float_color=False)
    try:
        target.begin()
        viewer.render(cam0)
        image = target.read()
        frame_ms = median_frame_ms(ctx, target, viewer.render, cameras)
    finally:
        target.release()
        viewer.release()
    return frame_ms, image


def compare_with_baseline(ctx, name: str, g, frames: int) -> dict:
    cameras = orbit_cameras(g, frames, 640, 360)
    ours, our_image = time_renderer(ctx, g, cameras, "gpu", float_color=False)
    baseline_ms, baseline_image = time_baseline(ctx, g, cameras)
    diff = np.abs(our_image[..., :3] - baseline_image[..., :3])
    return {
        "scene": name, "splats": len(g), "resolution": [640, 360],
        "ours_frame_ms": ours["frame_ms"], "baseline_frame_ms": baseline_ms,
        "speedup": baseline_ms / ours["frame_ms"],
        "image_mean_abs_diff": float(diff.mean()),
    }


def time_numpy_prepare(g, camera, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        twin.prepare(g, camera)
        times.append(1e3 * (time.perf_counter() - t0))
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--sizes", type=int, nargs="*", default=[100_000, 500_000, 1_000_000])
    parser.add_argument("--width", type=int, default=1280)
    parser.add_argument("--height", type=int, default=720)
    args = parser.parse_args()

    ctx = shared_headless_context()
    result = {
        "renderer": ctx.info["GL_RENDERER"],
        "gl_version": ctx.info["GL_VERSION"],
        "machine": platform.machine(),
        "resolution": [args.width, args.height],
        "frames": args.frames,
        "scenes": [],
    }
    for n in args.sizes:
        g = build_demo_gaussians(n_splats=n, seed=0)
        cameras = orbit_cameras(g, args.frames, args.width, args.height)
        gpu, _ = time_renderer(ctx, g, cameras, "gpu", float_color=False)
        cpu, _ = time_renderer(ctx, g, cameras, "cpu", float_color=False)
        every_fragment, _ = time_renderer(ctx, g, cameras, "gpu", float_color=False, skip_opaque=False)
        parted, one_draw = [], []  # alternated, so that the machine's drift falls on both
        for _ in range(2):
            parted.append(time_renderer(ctx, g, cameras, "gpu", float_color=False)[0]["frame_ms"])
            one_draw.append(time_renderer(ctx, g, cameras, "gpu", float_color=False, draw_parts=1)[0]["frame_ms"])
        result["scenes"].append({
            "splats": n,
            "gpu_sort": gpu,
            "cpu_sort": cpu,
            "skip_opaque_off_frame_ms": every_fragment["frame_ms"],
            "draw_parts": splat_renderer.DRAW_PARTS,
            "parts_frame_ms": float(np.median(parted)),
            "one_draw_frame_ms": float(np.median(one_draw)),
            "sort_speedup_gpu_vs_cpu": cpu["sort_ms"] / gpu["sort_ms"],
            "numpy_prepare_ms": time_numpy_prepare(g, cameras[0]),
        })
        print(json.dumps(result["scenes"][-1]), flush=True)

    comparisons = [("demo figure", build_demo_gaussians(n_splats=50_000, seed=0))]
    donut = Path(__file__).resolve().parents[2] / "shared" / "data" / "splats" / "gshairlod_donut_fused.ply"
    if donut.exists():
        comparisons.append((donut.name, load_gaussians(donut)))
    result["vs_baseline_viewer"] = [compare_with_baseline(ctx, name, g, args.frames) for name, g in comparisons]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

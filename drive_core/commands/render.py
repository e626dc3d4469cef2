"""`drive info`, `drive render` and `drive turntable`: look at a splat file."""

from __future__ import annotations

import argparse
import json

import numpy as np

from drive_core.gaussians import Gaussians


def _load(path: str, up: str) -> Gaussians:
    from drive_core.io import load_gaussians
    from drive_core.axes import up_axis_matrix

    g = load_gaussians(path)
    return g if up == "+Y" else g.transformed(up_axis_matrix(up))


def _background(args) -> tuple[float, float, float, float]:
    if args.transparent:
        return (0.0, 0.0, 0.0, 0.0)
    r, g, b = args.background
    return (r, g, b, 1.0)


def cmd_info(args) -> int:
    from drive_core.io import load_gaussians

    g = load_gaussians(args.file)
    lo, hi = g.bounds()
    opac = g.opacities
    scales = g.scales.max(axis=1)
    info = {
        "file": str(args.file),
        "count": len(g),
        "sh_degree": g.sh_degree,
        "bounds_min": [round(float(v), 6) for v in lo],
        "bounds_max": [round(float(v), 6) for v in hi],
        "opacity": {
            "min": float(opac.min()), "median": float(np.median(opac)), "mean": float(opac.mean()),
            "max": float(opac.max()), "below_0.05": float((opac < 0.05).mean()),
        },
        "max_scale": {"median": float(np.median(scales)), "p99": float(np.quantile(scales, 0.99))},
        "extra_properties": sorted(g.extras),
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['file']}: {info['count']:,} splats, SH degree {info['sh_degree']}")
    print(f"  bounds  min {info['bounds_min']}  max {info['bounds_max']}")
    o = info["opacity"]
    print(f"  opacity min {o['min']:.3f}  median {o['median']:.3f}  mean {o['mean']:.3f}  max {o['max']:.3f}"
          f"  ({100 * o['below_0.05']:.1f}% below 0.05)")
    print(f"  largest axis (σ) median {info['max_scale']['median']:.4g}  p99 {info['max_scale']['p99']:.4g}")
    if info["extra_properties"]:
        print(f"  extra properties: {', '.join(info['extra_properties'])}")
    return 0


def cmd_render(args) -> int:
    from drive_core.io.image import save_image
    from drive_core.render.offscreen import render_images, to_uint8
    from drive_core.render.views import framed_camera, parse_view

    g = _load(args.file, args.up)
    yaw = parse_view(args.view)
    lo, hi = g.robust_bounds(trim=0.01)
    cam = framed_camera(lo, hi, yaw, args.size[0], args.size[1])
    image = render_images(g, [cam], background=_background(args), sort=args.sort)[0]
    save_image(args.output, to_uint8(image, keep_alpha=args.transparent))
    print(f"wrote {args.output} ({args.size[0]}x{args.size[1]}, {len(g):,} splats, view {args.view})")
    return 0


def cmd_turntable(args) -> int:
    from drive_core.io.video import write_video
    from drive_core.progress import Progress
    from drive_core.render.offscreen import OffscreenTarget, shared_headless_context, to_uint8
    from drive_core.render.splat_renderer import SplatRenderer
    from drive_core.render.views import framed_camera

    g = _load(args.file, args.up)
    lo, hi = g.robust_bounds(trim=0.01)
    width, height = args.size
    ctx = shared_headless_context()
    renderer = SplatRenderer(ctx, sort=args.sort)
    target = OffscreenTarget(ctx, width, height)
    renderer.set_gaussians(g)

    def frames():
        with Progress(args.frames, "Rendering turntable") as bar:
            for i in range(args.frames):
                cam = framed_camera(lo, hi, 360.0 * i / args.frames, width, height)
                target.begin(_background(args))
                renderer.render(cam)
                yield to_uint8(target.read())
                bar.advance()

    try:
        count = write_video(args.output, frames(), fps=args.fps)
    finally:
        target.release()
        renderer.release()
    print(f"wrote {args.output} ({count} frames at {args.fps:g} fps, {width}x{height})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="splat count, SH degree, bounds and opacity statistics of a file")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_info)

    def common(p):
        p.add_argument("file", help="splats (.ply, compressed .ply, .splat, .spz, .sog, KHR .glb), or a mesh (.obj .glb .ply)")
        p.add_argument("-o", "--output", required=True)
        p.add_argument("--size", nargs=2, type=int, metavar=("W", "H"))
        p.add_argument("--up", default="+Y", help="the file's up axis: Y (default), Z, X, or negative as --up=-Y")
        p.add_argument("--background", nargs=3, type=float, default=(0.0, 0.0, 0.0), metavar=("R", "G", "B"))
        p.add_argument("--sort", choices=("gpu", "cpu"), default="gpu", help="depth sort on the GPU or with numpy")

    p = sub.add_parser("render", help="render one view to an image")
    common(p)
    p.set_defaults(size=(800, 800))
    p.add_argument("--view", default="front", help="front, back, left, right or orbit:DEG (default front)")
    p.add_argument("--transparent", action="store_true", help="transparent background (PNG with alpha)")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("turntable", help="render a 360° turntable video (H.264 MP4)")
    common(p)
    p.set_defaults(size=(640, 640), transparent=False)
    p.add_argument("--frames", type=int, default=96)
    p.add_argument("--fps", type=float, default=24.0)
    p.set_defaults(func=cmd_turntable)

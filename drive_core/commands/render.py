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


def _rig_skeleton(rig_path: str, up: str):
    """The skeleton of a rig file, turned from the file's `up` axis to +Y up like its splats."""
    from drive_core.axes import up_axis_matrix
    from drive_core.rig import read_rig

    skeleton = read_rig(rig_path).skeleton
    return skeleton if up == "+Y" else skeleton.transformed(up_axis_matrix(up))


def overlay_skeleton(image: np.ndarray, camera, skeleton) -> np.ndarray:
    """image: (H, W, 3) uint8, or (H, W, 4) straight alpha, rendered with `camera` -> a copy with
    the skeleton drawn over it, joints as dots and bones as lines in the studio's group colours;
    drawn pixels are opaque."""
    from drive_core.render.overlay import draw_skeleton

    radius = max(2.0, min(camera.width, camera.height) / 200)
    drawn = draw_skeleton(image[..., :3], camera, skeleton, joint_radius=radius)
    if image.shape[-1] == 3:
        return drawn
    alpha = np.where((drawn != image[..., :3]).any(axis=-1), 255, image[..., 3]).astype(np.uint8)
    return np.concatenate([drawn, alpha[..., None]], axis=-1)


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
    skeleton = _rig_skeleton(args.rig, args.up) if args.rig else None
    yaw = parse_view(args.view)
    lo, hi = g.robust_bounds(trim=0.01)
    cam = framed_camera(lo, hi, yaw, args.size[0], args.size[1])
    image = to_uint8(render_images(g, [cam], background=_background(args), sort=args.sort)[0],
                     keep_alpha=args.transparent)
    if skeleton is not None:
        image = overlay_skeleton(image, cam, skeleton)
    save_image(args.output, image)
    print(f"wrote {args.output} ({args.size[0]}x{args.size[1]}, {len(g):,} splats, view {args.view}"
          f"{', skeleton of ' + args.rig if args.rig else ''})")
    return 0


def cmd_turntable(args) -> int:
    from drive_core.io.video import write_video
    from drive_core.progress import Progress
    from drive_core.render.offscreen import OffscreenTarget, shared_headless_context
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
                yield target.read_rgb8()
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
    p.add_argument("--rig", metavar="R.rig.json", help="draw this rig's skeleton over the splats: joints as dots, "
                                                       "bones as lines, coloured by group (body, hair, cloth, "
                                                       "accessory) as in the studio")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("turntable", help="render a 360° turntable video (H.264 MP4)")
    common(p)
    p.set_defaults(size=(640, 640), transparent=False)
    p.add_argument("--frames", type=int, default=96)
    p.add_argument("--fps", type=float, default=24.0)
    p.set_defaults(func=cmd_turntable)

"""`drive animate`: a rigged character playing a motion clip (BVH or VRMA), rendered to MP4 or PNG frames."""

from __future__ import annotations

import argparse


def cmd_animate(args) -> int:
    from drive_core.workflows.animate import animate_file

    count = animate_file(args.file, args.rig, args.motion, output=args.output, frames_dir=args.frames,
                         camera=args.camera, size=tuple(args.size), fps=args.fps, in_place=args.in_place,
                         up=args.up, background=tuple(args.background), sort=args.sort)
    where = args.frames or args.output
    print(f"wrote {where} ({count} frames at {args.fps:g} fps, {args.size[0]}x{args.size[1]}, camera {args.camera})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("animate", help="render a rigged character playing a BVH or VRMA motion (H.264 MP4 or PNG frames)")
    p.add_argument("file", help="splats (.ply, compressed .ply, .splat, .spz, .sog, KHR .glb), or a mesh (.glb .vrm .obj ...): posed as discs on its surface; a --rig for a mesh skins its vertices")
    p.add_argument("--rig", help="NAME.rig.json with skin weights over the file's splats (default: rig the file now "
                                 "with the shipped models)")
    p.add_argument("--motion", required=True, help="BVH or VRM Animation (.vrma) clip, retargeted onto the rig")
    p.add_argument("-o", "--output", help="MP4 to write")
    p.add_argument("--frames", metavar="DIR", help="write a PNG sequence DIR/frame_0000.png ... instead of a video")
    p.add_argument("--camera", choices=("orbit", "front", "follow"), default="front")
    p.add_argument("--size", nargs=2, type=int, default=(640, 640), metavar=("W", "H"))
    p.add_argument("--fps", type=float, default=24.0)
    p.add_argument("--in-place", action="store_true", help="keep the hips at their rest x/z (walk on the spot)")
    p.add_argument("--up", default="+Y", help="the file's up axis: Y (default), Z, X, or negative as --up=-Y")
    p.add_argument("--background", nargs=3, type=float, default=(0.0, 0.0, 0.0), metavar=("R", "G", "B"))
    p.add_argument("--sort", choices=("gpu", "cpu"), default="gpu", help="depth sort on the GPU or with numpy")
    p.set_defaults(func=cmd_animate)

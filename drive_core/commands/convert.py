"""`drive convert IN OUT`: a splat file in another format (PLY, .splat, SPZ, SOG, glTF)."""

from __future__ import annotations

import argparse


def cmd_convert(args) -> int:
    from drive_core.axes import up_axis_matrix
    from drive_core.io import load_gaussians, save_gaussians

    g = load_gaussians(args.input)
    if args.up != "+Y":
        g = g.transformed(up_axis_matrix(args.up))
    save_gaussians(args.output, g, spz_version=args.spz_version)
    print(f"wrote {args.output} ({len(g):,} splats, SH degree {g.sh_degree})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from drive_core.io import SAVE_EXTENSIONS

    p = sub.add_parser("convert", help="convert a splat file to another format (see docs/formats.md)")
    p.add_argument("input", help="a splat file: .ply (INRIA or compressed), .splat, .spz, .sog, meta.json or its "
                                 "folder, .glb/.gltf with KHR_gaussian_splatting; a mesh is sampled")
    p.add_argument("output", help=f"the file to write, format from its extension: {', '.join(SAVE_EXTENSIONS)}")
    p.add_argument("--up", default="+Y", help="the input's up axis; the output is turned +Y up (default +Y: "
                                              "coordinates kept as they are)")
    p.add_argument("--spz-version", type=int, choices=(2, 3, 4), default=3,
                   help="SPZ version to write (default 3, gzip; 4 uses zstd and needs the zstandard package)")
    p.set_defaults(func=cmd_convert)

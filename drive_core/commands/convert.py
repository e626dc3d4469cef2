"""`drive convert IN OUT`: a splat file in another format (PLY, .splat, SPZ, SOG, glTF);
`drive convert DIR_OR_GLOB OUTDIR --to .spz`: every file of a folder or a glob (drive_core.workflows.batch)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from drive_core.errors import DriveValueError


def convert_one(source: Path, output: Path, up: str, spz_version: int):
    """Write `source`'s splats (turned from `up` to +Y up) to `output`; the Gaussians written."""
    from drive_core.axes import up_axis_matrix
    from drive_core.io import load_gaussians, save_gaussians

    g = load_gaussians(source)
    if up != "+Y":
        g = g.transformed(up_axis_matrix(up))
    save_gaussians(output, g, spz_version=spz_version)
    return g


@dataclass(frozen=True)
class ConvertJob:
    """One file of `drive convert DIR_OR_GLOB OUTDIR --to EXT`."""

    to: str
    up: str
    spz_version: int
    command = "convert"

    def options(self) -> dict:
        return {"to": self.to, "up": self.up, "spz_version": self.spz_version}

    def output_name(self, source: Path) -> str:
        return source.stem + self.to

    def setup(self, threads: int) -> None:
        return None

    def run(self, source: Path, output: Path) -> dict:
        g = convert_one(source, output, self.up, self.spz_version)
        return {"splats": len(g), "sh_degree": g.sh_degree}


def _extension(text: str) -> str:
    from drive_core.io import SAVE_EXTENSIONS

    ext = text.lower() if text.startswith(".") else "." + text.lower()
    if ext not in SAVE_EXTENSIONS:
        raise DriveValueError(f"--to {text!r}: use one of {', '.join(SAVE_EXTENSIONS)}")
    return ext


def cmd_convert(args) -> int:
    from drive_core.workflows.batch import is_batch_input

    if is_batch_input(args.input):
        return convert_folder(args)
    if args.to is not None or args.workers is not None:
        raise DriveValueError("--to and --workers are for a folder or a glob of files (one file: OUT names the "
                              "format)")
    g = convert_one(Path(args.input), Path(args.output), args.up, args.spz_version)
    print(f"wrote {args.output} ({len(g):,} splats, SH degree {g.sh_degree})")
    return 0


def convert_folder(args) -> int:
    from drive_core.io import SPLAT_EXTENSIONS
    from drive_core.io.mesh import MESH_EXTENSIONS
    from drive_core.workflows.batch import expand_inputs, output_folder, run_batch

    if args.to is None:
        raise DriveValueError("a folder or a glob needs --to EXT, the format of the outputs (e.g. --to .spz)")
    job = ConvertJob(_extension(args.to), args.up, args.spz_version)
    inputs = expand_inputs(args.input, tuple(sorted(set(SPLAT_EXTENSIONS) | set(MESH_EXTENSIONS))))
    result = run_batch(job, inputs, output_folder(args.output, "convert"), workers=args.workers or 1,
                       threads=1, label="Converting")
    print(result.summary_line(), file=sys.stderr if result.failed else sys.stdout)
    return 1 if result.failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    from drive_core.io import SAVE_EXTENSIONS

    p = sub.add_parser("convert", help="convert a splat file to another format (see docs/formats.md)")
    p.add_argument("input", help="a splat file: .ply (INRIA or compressed), .splat, .spz, .sog, meta.json or its "
                                 "folder, .glb/.gltf with KHR_gaussian_splatting; a mesh is sampled. Or a folder "
                                 "or a quoted glob of such files (with --to)")
    p.add_argument("output", help=f"the file to write, format from its extension: {', '.join(SAVE_EXTENSIONS)}; "
                                  "for a folder or a glob, the folder OUTDIR of the outputs and report.json")
    p.add_argument("--to", metavar="EXT", help=f"a folder or a glob: the outputs' format ({', '.join(SAVE_EXTENSIONS)}); "
                                              "files whose output is newer and made with the same options are "
                                              "skipped")
    p.add_argument("--workers", type=int, metavar="N", help="a folder or a glob: N files at once in N processes")
    p.add_argument("--up", default="+Y", help="the input's up axis; the output is turned +Y up (default +Y: "
                                              "coordinates kept as they are)")
    p.add_argument("--spz-version", type=int, choices=(2, 3, 4), default=3,
                   help="SPZ version to write (default 3, gzip; 4 uses zstd and needs the zstandard package)")
    p.set_defaults(func=cmd_convert)

"""`drive rig` (skeleton + skinning from a splat or mesh file) and `drive skin` (skinning only,
for a given skeleton)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from drive_core.errors import DriveValueError

#: torch threads of one `drive rig FILE` (a batch: max(1, cores // workers) per worker).
DEFAULT_THREADS = 2


def default_output(input_path: str) -> Path:
    p = Path(input_path)
    return p.with_name(p.stem + ".rig.json")


def load_input(path: str):
    """(Gaussians, points to skin (N, 3), what they are): splats skin their means, meshes their
    vertices in file order."""
    from drive_core.workflows.character import is_mesh_file
    from drive_core.io import load_gaussians
    from drive_core.io.mesh import mesh_to_gaussians

    if is_mesh_file(path):
        splats = mesh_to_gaussians(path)
        return splats.gaussians, splats.vertices, "mesh vertices"
    g = load_gaussians(path)
    return g, g.means, "Gaussians"


def _rigger(args, threads: int | None = None):
    from drive_core.rigging.rigger import Rigger

    t0 = time.perf_counter()
    rigger = Rigger.from_pretrained(args.models, threads=threads or args.threads or DEFAULT_THREADS,
                                    joints=getattr(args, "joints", "gsdiff"),
                                    pull_inside=not getattr(args, "no_pull_inside", False),
                                    secondary=getattr(args, "predictor", None))
    return rigger, time.perf_counter() - t0


def _axes(args) -> tuple[str | None, str | None]:
    if args.facing and not args.up:
        raise DriveValueError("--facing needs --up too (or leave both out to detect them)")
    return args.up, args.facing


def parse_density(text: str | None):
    """`--density`: None, one number for every group ("0.7"), or per group ("hair=0.3,cloth=0.7";
    groups not named keep the default) -> None, a float or {group: float}."""
    from drive_core.rigging.gsdiff import SECONDARY_GROUPS

    if text is None:
        return None
    pairs = [part.partition("=") for part in text.split(",")] if "=" in text else [("", "", text)]
    out = {}
    for name, _, number in pairs:
        name = name.strip()
        if name and name not in SECONDARY_GROUPS:
            raise DriveValueError(f"--density: unknown group {name!r} (use {', '.join(SECONDARY_GROUPS)})")
        try:
            out[name] = float(number)
        except ValueError:
            raise DriveValueError(f"--density {text!r}: give a number in [0, 1] or GROUP=NUMBER,... "
                                  "(e.g. hair=0.3,cloth=0.7)") from None
        if not 0.0 <= out[name] <= 1.0:
            raise DriveValueError(f"--density {text!r}: densities lie in [0, 1]")
    return out.pop("") if "" in out else out


def parse_groups(text: str) -> tuple[str, ...]:
    """`--resample hair,cloth` -> ("hair", "cloth"), each a secondary group."""
    from drive_core.rigging.gsdiff import SECONDARY_GROUPS

    groups = tuple(g.strip() for g in text.split(",") if g.strip())
    bad = [g for g in groups if g not in SECONDARY_GROUPS]
    if bad or not groups:
        raise DriveValueError(f"--resample {text!r}: name groups among {', '.join(SECONDARY_GROUPS)}")
    return groups


@dataclass(frozen=True)
class RigSettings:
    """`drive rig`'s options, as one file or a batch of files is rigged with them."""

    models: str | None = None
    joints: str = "gsdiff"
    predictor: str | None = None
    no_pull_inside: bool = False
    steps: int | None = None
    seed: int = 0
    up: str | None = None
    facing: str | None = None
    density: float | dict | None = None
    keep: str | None = None
    resample: tuple[str, ...] = ()
    fill: bool = False
    threads: int | None = None

    @classmethod
    def from_args(cls, args) -> "RigSettings":
        if args.steps is not None and args.steps < 1:
            raise DriveValueError("--steps must be at least 1")
        up, facing = _axes(args)
        if args.joints == "shape" and (args.keep or args.density or args.predictor):
            raise DriveValueError("--joints shape builds every joint from the shape: --keep, --density and "
                                  "--predictor do not apply")
        return cls(models=args.models, joints=args.joints, predictor=args.predictor,
                   no_pull_inside=args.no_pull_inside, steps=args.steps, seed=args.seed, up=up, facing=facing,
                   density=parse_density(args.density), keep=args.keep, resample=parse_groups(args.resample),
                   fill=args.fill, threads=args.threads)

    def keep_skeleton(self, source: Path):
        """--keep: the rig file's skeleton; with a folder, its NAME.rig.json for `source`."""
        from drive_core.errors import DriveFormatError
        from drive_core.rig import read_rig

        if self.keep is None:
            return None
        keep = Path(self.keep)
        if keep.is_dir():
            keep = keep / default_output(str(source)).name
            if not keep.is_file():
                raise DriveFormatError(keep, "no such rig to keep joints of (--keep folder)")
        return read_rig(keep).skeleton


def rig_one(rigger: Callable, settings: RigSettings, source: Path, output: Path) -> tuple:
    """Rig `source` into `output` (NAME.rig.json) with `rigger()` (called once the input is read,
    so a bad file fails before models load): (RigResult, skinned point count, what they are,
    seconds of rigging)."""
    from drive_core.rig import write_rig

    keep = settings.keep_skeleton(source)
    g, points, what = load_input(str(source))
    if settings.joints == "shape":  # no models: joints along the shape, skinned by distance
        from drive_core.rigging.rigger import RigResult
        from drive_core.rigging.shape_skeleton import shape_rig

        t0 = time.perf_counter()
        result = RigResult(shape_rig(g, points, source=source.name))
        result.timings["shape skeleton and skinning"] = time.perf_counter() - t0
    else:
        rigger = rigger()
        t0 = time.perf_counter()
        result = rigger.rig(g, skin_points=points, steps=settings.steps, seed=settings.seed, up=settings.up,
                            facing=settings.facing, source=source.name, density=settings.density, keep=keep,
                            resample=settings.resample, fill=settings.fill)
    rig_s = time.perf_counter() - t0
    write_rig(output, result.rig)
    return result, len(points), what, rig_s


class RigJob:
    """`drive rig DIR_OR_GLOB -o OUTDIR`: one file of the batch (drive_core.workflows.batch)."""

    command = "rig"

    def __init__(self, settings: RigSettings):
        self.settings, self.rigger, self.threads = settings, None, None

    def __getstate__(self) -> dict:  # the models load in each worker, not in the pickle
        return {"settings": self.settings}

    def __setstate__(self, state: dict) -> None:
        self.settings, self.rigger, self.threads = state["settings"], None, None

    def options(self) -> dict:
        out = asdict(self.settings)
        out.pop("threads")
        out["resample"] = list(out["resample"])
        return out

    def output_name(self, source: Path) -> str:
        return default_output(str(source)).name

    def setup(self, threads: int) -> None:
        self.threads = threads

    def loaded_rigger(self):
        """The process's Rigger, its models loaded at the first file that is read."""
        if self.rigger is None:
            self.rigger = _rigger(self.settings, self.threads)[0]
        return self.rigger

    def run(self, source: Path, output: Path) -> dict:
        result, _, _, _ = rig_one(self.loaded_rigger, self.settings, source, output)
        return {"joints": len(result.rig.skeleton), "warnings": list(result.warnings)}


def cmd_rig(args) -> int:
    from drive_core.workflows.batch import is_batch_input

    settings = RigSettings.from_args(args)
    if is_batch_input(args.input):
        return rig_folder(args, settings)
    if args.workers is not None:
        raise DriveValueError("--workers is for a folder or a glob of files")
    loaded = []

    def rigger():
        loaded.append(_rigger(settings))
        return loaded[0][0]

    out = Path(args.output) if args.output else default_output(args.input)
    result, count, what, rig_s = rig_one(rigger, settings, Path(args.input), out)
    load_s = loaded[0][1] if loaded else 0.0
    for w in result.warnings:
        print(f"drive: warning: {w}", file=sys.stderr)
    sk = result.rig.skeleton
    counts = {grp: sum(1 for x in sk.groups if x == grp) for grp in ("body", "hair", "cloth", "accessory")}
    report = {"output": str(out), "joints": len(sk), "groups": counts, "skinned": f"{count:,} {what}",
              "up_facing_confidence": round(result.orientation_confidence, 3), "load_seconds": round(load_s, 3),
              "rig_seconds": round(rig_s, 3), "stages": {k: round(v, 3) for k, v in result.timings.items()}}
    print(json.dumps(report, indent=1))
    return 0


def rig_folder(args, settings: RigSettings) -> int:
    """Folder or glob mode: every splat or mesh file rigged into OUTDIR (drive_core.workflows.batch)."""
    from drive_core.io import SPLAT_EXTENSIONS
    from drive_core.io.mesh import MESH_EXTENSIONS
    from drive_core.workflows.batch import expand_inputs, output_folder, run_batch

    inputs = expand_inputs(args.input, tuple(sorted(set(SPLAT_EXTENSIONS) | set(MESH_EXTENSIONS))))
    outdir = output_folder(args.output, "rig")
    result = run_batch(RigJob(settings), inputs, outdir, workers=args.workers or 1, threads=args.threads,
                       label="Rigging")
    print(result.summary_line(), file=sys.stderr if result.failed else sys.stdout)
    return 1 if result.failed else 0


def cmd_skin(args) -> int:
    from drive_core.rig import Rig, read_rig, write_rig

    up, facing = _axes(args)
    skeleton = read_rig(args.skeleton).skeleton
    g, points, what = load_input(args.input)
    rigger, load_s = _rigger(args)
    t0 = time.perf_counter()
    skin = rigger.skin(g, skeleton, skin_points=points, up=up, facing=facing)
    write_rig(args.output, Rig(skeleton, skin, source=Path(args.input).name))
    print(json.dumps({"output": args.output, "joints": len(skeleton), "skinned": f"{len(points):,} {what}",
                      "load_seconds": round(load_s, 3), "skin_seconds": round(time.perf_counter() - t0, 3)}, indent=1))
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--up", help="the file's up axis (+Y, +Z, -Y, ...); default: detected")
    p.add_argument("--facing", help="the axis the character faces (+Z, -Z, ...); default: detected")
    p.add_argument("--models", metavar="DIR", help="checkpoint folder (default: the shipped assets/models)")
    p.add_argument("--threads", type=int, help=f"torch threads (default {DEFAULT_THREADS}; a folder: "
                                               "max(1, cores // workers) per worker)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="predict a skeleton (body, hair, cloth joints) and skin weights")
    p.add_argument("input", help="splats (.ply, compressed .ply, .splat, .spz, .sog, KHR .glb), or a mesh (.glb, "
                                 ".obj, ...); or a folder or a quoted glob ('chars/*.ply') of such files")
    p.add_argument("-o", "--output", help="NAME.rig.json to write (default: beside the input); for a folder or a "
                                          "glob, the folder OUTDIR to write each NAME.rig.json and report.json in "
                                          "(files whose rig is newer and made with the same options are skipped)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="a folder or a glob: rig N files at once in N processes (default 1)")
    p.add_argument("--steps", type=int, help="denoising steps of both diffusion models (default: 4 for the body "
                                             "and for hair and cloth, chosen on the validation split)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--joints", choices=("gsdiff", "regression", "shape"), default="gsdiff",
                   help="joint predictor: GSDiff (default, the paper's method), the direct-regression "
                        "baseline (docs/results.md compares them), or shape: for a character that is not "
                        "humanoid (an animal, a fish), joints along its shape (a Reeb graph of geodesic "
                        "distance) skinned by distance, no models")
    p.add_argument("--predictor", choices=("gsdiff", "regression"),
                   help="secondary (hair, cloth) joint predictor alone: GSDiff's consensus of 24 samples or "
                        "the one-pass regression baseline (default: as --joints)")
    p.add_argument("--density", metavar="D",
                   help="how many secondary joints, 0-1: 0 only the joints every sample agrees on, 1 every "
                        "joint any sample proposes; default the expected-IoU choice (= 0.5). One number, or per "
                        "group: hair=0.3,cloth=0.7 (groups not named keep the default)")
    p.add_argument("--keep", metavar="KEEP.rig.json",
                   help="keep this rig's body joints and the secondary joints outside --resample exactly "
                        "(names, parents, positions) and sample the rest anew around them")
    p.add_argument("--resample", default="hair,cloth,accessory", metavar="GROUPS",
                   help="with --keep: the groups sampled anew (default hair,cloth,accessory: all secondary)")
    p.add_argument("--fill", action="store_true",
                   help="with --keep: keep KEEP's joints of the --resample groups too and add new ones only where "
                        "none is kept (re-sample a region: delete its joints from KEEP first)")
    p.add_argument("--no-pull-inside", action="store_true",
                   help="keep body joints where the model puts them, even outside the character")
    _common(p)
    p.set_defaults(func=cmd_rig)

    s = sub.add_parser("skin", help="skin weights for a given skeleton (its joint order kept)")
    s.add_argument("input", help="the splat or mesh file the skeleton belongs to")
    s.add_argument("--skeleton", required=True, metavar="SKEL.rig.json")
    s.add_argument("-o", "--output", required=True, metavar="OUT.rig.json")
    _common(s)
    s.set_defaults(func=cmd_skin)

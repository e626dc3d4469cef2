"""`drive rig` (skeleton + skinning from a splat or mesh file) and `drive skin` (skinning only,
for a given skeleton)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from drive_core.errors import DriveValueError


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


def _rigger(args):
    from drive_core.rigging.rigger import Rigger

    t0 = time.perf_counter()
    rigger = Rigger.from_pretrained(args.models, threads=args.threads, joints=getattr(args, "joints", "gsdiff"),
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


def cmd_rig(args) -> int:
    from drive_core.rig import read_rig, write_rig

    if args.steps is not None and args.steps < 1:
        raise DriveValueError("--steps must be at least 1")
    density = parse_density(args.density)
    resample = parse_groups(args.resample)
    up, facing = _axes(args)
    keep = None if args.keep is None else read_rig(args.keep).skeleton
    g, points, what = load_input(args.input)
    rigger, load_s = _rigger(args)
    t0 = time.perf_counter()
    result = rigger.rig(g, skin_points=points, steps=args.steps, seed=args.seed, up=up, facing=facing,
                        source=Path(args.input).name, density=density, keep=keep, resample=resample)
    rig_s = time.perf_counter() - t0
    out = Path(args.output) if args.output else default_output(args.input)
    write_rig(out, result.rig)
    for w in result.warnings:
        print(f"drive: warning: {w}", file=sys.stderr)
    sk = result.rig.skeleton
    counts = {grp: sum(1 for x in sk.groups if x == grp) for grp in ("body", "hair", "cloth", "accessory")}
    report = {"output": str(out), "joints": len(sk), "groups": counts, "skinned": f"{len(points):,} {what}",
              "up_facing_confidence": round(result.orientation_confidence, 3), "load_seconds": round(load_s, 3),
              "rig_seconds": round(rig_s, 3), "stages": {k: round(v, 3) for k, v in result.timings.items()}}
    print(json.dumps(report, indent=1))
    return 0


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
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help="predict a skeleton (body, hair, cloth joints) and skin weights")
    p.add_argument("input", help="splats (.ply, compressed .ply, .splat, .spz, .sog, KHR .glb), or a mesh (.glb, .obj, ...)")
    p.add_argument("-o", "--output", help="NAME.rig.json to write (default: beside the input)")
    p.add_argument("--steps", type=int, help="denoising steps of both diffusion models (default: 4 for the body "
                                             "and for hair and cloth, chosen on the validation split)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--joints", choices=("gsdiff", "regression"), default="gsdiff",
                   help="joint predictor: GSDiff (default, the paper's method) or the direct-regression "
                        "baseline (docs/results.md compares them)")
    p.add_argument("--predictor", choices=("gsdiff", "regression"),
                   help="secondary (hair, cloth) joint predictor alone: GSDiff's consensus of 48 samples or "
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

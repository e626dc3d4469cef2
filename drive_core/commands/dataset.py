"""`drive dataset build | show | export | fetch-real`: training data for the rigger."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def cmd_build(args) -> int:
    from drive_core.data.dataset import BuildSpec, build

    spec = BuildSpec(out=Path(args.out), source="synthetic" if args.synthetic is not None else str(args.source),
                     count=args.synthetic or 0, seed=args.seed, splats=args.splats, view_size=args.view_size,
                     points=args.points, rest_poses=args.rest_poses, proportions=args.proportions,
                     categories=tuple(c for c in (args.categories or "").split(",") if c),
                     humanoid_rigs=args.humanoid_rigs)
    manifest = build(spec, workers=args.workers)
    counts = {s: sum(1 for x in manifest["samples"] if x["split"] == s) for s in ("train", "val", "test")}
    built = sum(1 for x in manifest["samples"] if (Path(args.out) / x["file"]).exists())
    print(f"{args.out}: {built} of {len(manifest['samples'])} samples built "
          f"(train {counts['train']}, val {counts['val']}, test {counts['test']})")
    return 0 if built == len(manifest["samples"]) else 1


def cmd_show(args) -> int:
    from drive_core.data.dataset import sample_path
    from drive_core.data.sample import read_sample
    from drive_core.io.image import save_image
    from drive_core.render.overlay import draw_skeleton
    from drive_core.render.views import VIEW_NAMES, canonical_cameras

    sample = read_sample(sample_path(args.dir, args.index))
    size = sample.views.shape[1]
    cams = canonical_cameras(size, size)
    panels = [draw_skeleton(sample.views[VIEW_NAMES.index(name)], cams[name], sample.skeleton, max(1.5, size / 160))
              for name in ("front", "left")]
    save_image(args.output, np.concatenate(panels, axis=1))
    groups = {g: sample.skeleton.groups.count(g) for g in ("body", "hair", "cloth", "accessory")}
    print(f"wrote {args.output}: sample {args.index}, {len(sample.gaussians):,} splats, joints {groups}")
    return 0


def cmd_export(args) -> int:
    from drive_core.data.dataset import sample_path
    from drive_core.data.sample import read_sample
    from drive_core.io import save_gaussians
    from drive_core.rig import Rig, write_rig

    sample = read_sample(sample_path(args.dir, args.index))
    gaussians, rig = sample.rig_in_file_units()
    ply = Path(f"{args.out}.ply")
    save_gaussians(ply, gaussians)
    write_rig(Path(f"{args.out}.rig.json"), Rig(rig.skeleton, rig.skin, source=ply.name))
    print(f"wrote {ply} and {args.out}.rig.json (+ .rig.npz): {len(gaussians):,} splats, {len(rig.skeleton)} joints")
    return 0


#: `drive dataset fetch-real`'s manifest when --manifest is not given (relative to the cwd).
DEFAULT_REAL_MANIFEST = Path("../shared/data/real/real_characters.tsv")


def cmd_fetch_real(args) -> int:
    from drive_core.data.real_characters import fetch
    from drive_core.errors import DriveFormatError

    manifest = Path(args.manifest)
    if not manifest.is_file():
        raise DriveFormatError(manifest, "no such manifest; pass --manifest PATH (the list of real characters, "
                                         "real_characters.tsv)")
    formats = args.formats.split(",") if args.formats else None
    index = fetch(manifest, args.out, mirrors=args.mirrors, formats=formats)
    for line in fetch_report(index, Path(args.out)):
        print(line)
    return min(index["counts"]["failed"], 100)


def fetch_report(index: dict, out: Path) -> list[str]:
    """Lines summing up a fetch index: statuses, kept files per format and split, failures."""
    kept = [e for e in index["rows"] if e["status"] in ("written", "present")]
    counts = ", ".join(f"{n} {s}" for s, n in index["counts"].items())
    size = sum(e["bytes"] for e in kept)
    lines = [f"{out}: {len(index['rows'])} rows: {counts}; {len(kept)} files, {size / 1e6:.1f} MB "
             f"(index: {out / 'index.json'})"]
    for fmt in sorted({e["format"] for e in kept}):
        per_split = {s: sum(e["format"] == fmt and e["split"] == s for e in kept) for s in ("train", "val", "test")}
        lines.append(f"  {fmt}: " + ", ".join(f"{s} {n}" for s, n in per_split.items()))
    lines += [f"  failed line {e['line']} ({e['source']}): {e['error']}" for e in index["rows"]
              if e["status"] == "failed"]
    return lines


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="build and inspect training datasets")
    dsub = p.add_subparsers(dest="dataset_command", required=True)

    b = dsub.add_parser("build", help="build (or resume) a dataset of rigged characters")
    what = b.add_mutually_exclusive_group(required=True)
    what.add_argument("--synthetic", type=int, metavar="N", help="N procedural characters")
    what.add_argument("--from", dest="source", metavar="DIR",
                      help="a folder of rigged .glb/.gltf/.vrm files (a `dataset fetch-real` folder keeps its splits)")
    b.add_argument("--out", required=True, metavar="DIR")
    b.add_argument("--workers", type=int, default=2)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--splats", type=int, default=20_000, help="Gaussians per character (default 20000)")
    b.add_argument("--view-size", type=int, default=128, help="canonical view resolution (default 128)")
    b.add_argument("--points", type=int, default=2048, help="farthest-point samples stored (default 2048)")
    b.add_argument("--rest-poses", choices=("random", "tpose"), default="random",
                   help="synthetic characters in random rest poses between T and A (default), or all in the "
                        "T-pose (the data the shipped models were trained on)")
    b.add_argument("--proportions", choices=("anime", "chibi"), default="anime",
                   help="synthetic characters with the body model's anime proportions (default), or "
                        "super-deformed: heads up to half the height over short, thick bodies")
    b.add_argument("--categories", metavar="LIST",
                   help="with --from a `dataset fetch-real` folder: only these categories, e.g. realistic,stylised")
    b.add_argument("--humanoid-rigs", action="store_true",
                   help="with --from a `dataset fetch-real` folder: only the files whose rig imports as humanoid "
                        "(every core body joint named), whatever their category")
    b.set_defaults(func=cmd_build)

    s = dsub.add_parser("show", help="a sample's front and side views with its skeleton")
    s.add_argument("dir")
    s.add_argument("--index", type=int, required=True)
    s.add_argument("-o", "--output", required=True)
    s.set_defaults(func=cmd_show)

    e = dsub.add_parser("export", help="a sample as PREFIX.ply + PREFIX.rig.json (+ .npz)")
    e.add_argument("dir")
    e.add_argument("--index", type=int, required=True)
    e.add_argument("--out", required=True, metavar="PREFIX")
    e.set_defaults(func=cmd_export)

    f = dsub.add_parser("fetch-real", help="fetch (or resume) the real rigged characters of a manifest, "
                                           "checking each file's sha256")
    f.add_argument("--manifest", default=str(DEFAULT_REAL_MANIFEST), metavar="PATH",
                   help=f"the manifest TSV (default {DEFAULT_REAL_MANIFEST})")
    f.add_argument("--out", required=True, metavar="DIR",
                   help="folder written: SPLIT/CATEGORY/IDENTITY/FILE + index.json")
    f.add_argument("--mirrors", metavar="DIR", help="folder of git mirrors (OWNER+NAME/...); repositories "
                                                     "without one are fetched from GitHub")
    f.add_argument("--formats", metavar="LIST", help="comma-separated formats or extensions to fetch, e.g. "
                                                     "glb,gltf,vrm (default: all)")
    f.set_defaults(func=cmd_fetch_real)

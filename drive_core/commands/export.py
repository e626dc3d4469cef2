"""`drive export glb|vrm|bvh|ply-sequence`: a rigged character and its motion for other tools."""

from __future__ import annotations

import argparse


def cmd_glb(args) -> int:
    from drive_core.workflows.export import export_glb

    info = export_glb(args.file, args.rig, args.output, motion_path=args.motion, up=args.up)
    clip = f", animation of {info['frames']} frames" if info["frames"] else ""
    print(f"wrote {args.output} ({info['count']:,} {info['kind']} skinned to {info['joints']} joints{clip})")
    return 0


def cmd_vrm(args) -> int:
    from pathlib import Path

    from drive_core.io.vrm_export import VrmMeta
    from drive_core.workflows.export import export_vrm

    meta = VrmMeta(name=args.name or Path(args.file).stem, authors=tuple(args.author or ("Unknown",)),
                   version=args.model_version, copyright_information=args.copyright,
                   contact_information=args.contact, avatar_permission=args.avatar_permission,
                   commercial_usage=args.commercial_usage, credit_notation=args.credit,
                   allow_redistribution=args.allow_redistribution, modification=args.modification,
                   other_license_url=args.other_license_url)
    info = export_vrm(args.file, args.rig, args.output, meta=meta, up=args.up)
    print(f"wrote {args.output} (VRM 1.0: {info['vertices']:,} vertices, {info['joints']} joints, "
          f"{info['bones']} humanoid bones, {info['springs']} spring chains, {info['colliders']} colliders; "
          f"{info['facing']})")
    return 0


def cmd_bvh(args) -> int:
    from drive_core.workflows.export import export_bvh

    frames = export_bvh(args.rig, args.motion, args.output, fps=args.fps, in_place=args.in_place)
    print(f"wrote {args.output} ({frames} frames retargeted onto {args.rig})")
    return 0


def cmd_ply_sequence(args) -> int:
    from drive_core.workflows.export import export_ply_sequence

    frames = export_ply_sequence(args.file, args.rig, args.motion, args.out, fps=args.fps, up=args.up,
                                 in_place=args.in_place)
    print(f"wrote {frames} posed PLY files to {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="export a rigged character (GLB, VRM), a retargeted motion (BVH) or posed PLY frames")
    kinds = p.add_subparsers(dest="kind", required=True)

    def rigged(q, motion_required: bool):
        q.add_argument("--rig", help="NAME.rig.json with skin weights (default: rig the file now with the shipped "
                                     "models; bvh needs one)")
        q.add_argument("--motion", required=motion_required, help="BVH or VRM Animation (.vrma) clip, retargeted "
                                                                  "onto the rig")

    def clip_options(q):
        q.add_argument("--fps", type=float, help="resample the clip to this rate (default: the clip's own)")
        q.add_argument("--in-place", action="store_true", help="keep the hips at their rest x/z")

    q = kinds.add_parser("glb", help="rigged GLB: splats (KHR_gaussian_splatting) or the mesh, skin, animation")
    q.add_argument("file", help="3DGS .ply/.splat, or a mesh (.obj .glb .ply ...) whose vertices the rig skins")
    rigged(q, motion_required=False)
    q.add_argument("-o", "--output", required=True)
    q.add_argument("--up", default="+Y", help="the file's up axis (default Y)")
    q.set_defaults(func=cmd_glb)

    q = kinds.add_parser("vrm", help="VRM 1.0 avatar of a rigged mesh: humanoid bones, spring bones, materials")
    q.add_argument("file", help="a mesh (.glb .vrm .obj ...) whose vertices the rig skins")
    q.add_argument("--rig", help="NAME.rig.json with skin weights over the mesh's vertices (default: rig the file now "
                                 "with the shipped models)")
    q.add_argument("-o", "--output", required=True, help="OUT.vrm")
    q.add_argument("--up", default="+Y", help="the file's up axis (default Y)")
    meta = q.add_argument_group("VRM meta and licence (VRM Public License 1.0 fields; defaults are the spec's)")
    meta.add_argument("--name", help="model name (default: the input file's name)")
    meta.add_argument("--author", action="append", help="an author (repeat for several; default: Unknown)")
    meta.add_argument("--model-version", help="the model's version string")
    meta.add_argument("--copyright", help="copyright information")
    meta.add_argument("--contact", help="the authors' contact information")
    meta.add_argument("--avatar-permission", default="onlyAuthor",
                      help="onlyAuthor (default), onlySeparatelyLicensedPerson or everyone")
    meta.add_argument("--commercial-usage", default="personalNonProfit",
                      help="personalNonProfit (default), personalProfit or corporation")
    meta.add_argument("--credit", default="required", help="credit notation: required (default) or unnecessary")
    meta.add_argument("--allow-redistribution", action="store_true")
    meta.add_argument("--modification", default="prohibited",
                      help="prohibited (default), allowModification or allowModificationRedistribution")
    meta.add_argument("--other-license-url", help="URL of further licence terms")
    q.set_defaults(func=cmd_vrm)

    q = kinds.add_parser("bvh", help="the motion retargeted onto the rig's skeleton, as BVH")
    rigged(q, motion_required=True)
    q.add_argument("-o", "--output", required=True)
    clip_options(q)
    q.set_defaults(func=cmd_bvh)

    q = kinds.add_parser("ply-sequence", help="one posed 3DGS PLY per frame: OUT/frame_0000.ply ...")
    q.add_argument("file", help="splats (.ply, compressed .ply, .splat, .spz, .sog, KHR .glb), or a mesh (sampled as discs; a --rig for a mesh skins its vertices)")
    rigged(q, motion_required=True)
    q.add_argument("--out", required=True, metavar="DIR")
    q.add_argument("--up", default="+Y", help="the file's up axis (default Y)")
    clip_options(q)
    q.set_defaults(func=cmd_ply_sequence)

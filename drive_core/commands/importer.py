"""`drive import`: a skinned glTF/GLB/VRM/FBX file's own skeleton and weights as a rig file."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from drive_core.skeleton import CORE_BODY_JOINTS


def summary(rigged, output: str) -> str:
    """One line: joints, core body joints found, secondary joints by group, vertices."""
    sk = rigged.skeleton
    missing = [n for n in CORE_BODY_JOINTS if n not in rigged.body_found]
    body = f"{len(rigged.body_found)}/{len(CORE_BODY_JOINTS)} core body joints"
    if missing:
        shown = ", ".join(missing[:4]) + (", ..." if len(missing) > 4 else "")
        body += f" (missing {shown})"
    groups = Counter(g for g in sk.groups if g != "body")
    secondary = ", ".join(f"{g} {groups[g]}" for g in ("hair", "cloth", "accessory") if groups[g]) or "none"
    return (f"wrote {output}: {len(sk)} joints, {body}, secondary joints: {secondary}; "
            f"{len(rigged.vertices):,} vertices; body names from {rigged.naming}"
            + (f"; spring settings for {len(rigged.springs)} chains" if rigged.springs else ""))


def cmd_import(args) -> int:
    from drive_core.io.gltf import load_rigged
    from drive_core.rig import Rig, write_rig

    rigged = load_rigged(args.file)
    write_rig(args.output, Rig(rigged.skeleton, rigged.skin, source=Path(args.file).name, springs=rigged.springs))
    print(summary(rigged, args.output))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("import", help="write a skinned glTF/GLB/VRM/FBX file's skeleton and weights as a rig file")
    p.add_argument("file", help="skinned .glb, .gltf, .vrm or .fbx (FBX through the assimp tool)")
    p.add_argument("-o", "--output", required=True, help="NAME.rig.json (weights go to NAME.rig.npz beside it)")
    p.set_defaults(func=cmd_import)

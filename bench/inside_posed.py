"""Body joints inside synthetic characters in random rest poses, arms down among them. Prints JSON.

Every character of the --splits of a synthetic dataset (its canonical Gaussians and skeleton,
height 1, +Y up, +Z facing) is rigged by the full rigger with those axes given, as `drive rig
--up +Y --facing +Z` would; the report gives, per split and for the characters whose arms hang
down (both upper arms more than --arms-down degrees below the horizontal, from the reference
skeleton), the share of the predicted core body joints inside the character
(drive_core.evaluation.real.inside_share, the test the rigger pulls joints in with) and how many
characters have all of them inside.

    .venv/bin/python bench/inside_posed.py [--data data/posed500] [--splits val test] [--arms-down 45] [--models DIR]
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np

from drive_core.evaluation.benchmark import load_trainset, read_sample
from drive_core.evaluation.real import inside_share
from drive_core.rigging.rigger import Rigger
from drive_core.skeleton import Skeleton


def arm_drop_degrees(skeleton: Skeleton) -> float:
    """The smaller of the two upper arms' angles below the horizontal (degrees; negative above)."""
    drops = []
    for side in "LR":
        a, b = (skeleton.positions[skeleton.names.index(f"J_Bip_{side}_{j}")] for j in ("UpperArm", "LowerArm"))
        d = (b - a) / np.linalg.norm(b - a)
        drops.append(float(np.degrees(np.arcsin(np.clip(-d[1], -1.0, 1.0)))))
    return min(drops)


def summary(rows: list[dict]) -> dict:
    shares = [r["inside"] for r in rows]
    return {"characters": len(rows), "mean_inside": float(np.mean(shares)) if rows else None,
            "all_inside": sum(s == 1.0 for s in shares)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("data/posed500"))
    parser.add_argument("--splits", nargs="+", default=["val", "test"])
    parser.add_argument("--arms-down", type=float, default=45.0, help="degrees below the horizontal")
    parser.add_argument("--models", type=Path, default=None)
    args = parser.parse_args()

    manifest = json.loads((args.data / "manifest.json").read_text())
    trainset = load_trainset(args.data, progress=False)
    rigger = Rigger.from_pretrained(args.models)
    report = {"machine": platform.machine(), "data": str(args.data), "arms_down_degrees": args.arms_down, "splits": {}}
    for split in args.splits:
        rows = []
        for row in trainset.indices(split):
            sample = read_sample(args.data / manifest["samples"][int(row)]["file"])
            g = sample.gaussians
            rig = rigger.rig(g, skin_points=g.means[:1], seed=0, up="+Y", facing="+Z").rig
            share, counted = inside_share(rig.skeleton, g.means, 1.0)
            rows.append({"row": int(row), "arm_drop_degrees": arm_drop_degrees(sample.skeleton), "inside": share,
                         "core_joints": counted})
        down = [r for r in rows if r["arm_drop_degrees"] > args.arms_down]
        report["splits"][split] = {"all": summary(rows), "arms_down": summary(down),
                                   "outside": [r for r in rows if r["inside"] < 1.0]}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()

"""Characters holding a long prop. Prints JSON.

Each of the first --count validation characters of a synthetic dataset (its canonical Gaussians
and skeleton, height 1) is given a staff in its right hand: --length of the height long, three
quarters of it in front of the hand, pointing within ±35° of +Z (seeded), a cylinder of 2,500
brown Gaussians of radius 0.012 (drive_core.data.props). The full rigger (orientation detected) rigs it; the report gives,
per character and on average, body IoU, body MJE (fraction of the height), the share of body
joints inside the character (drive_core.evaluation.real.joint_figures, scored against the
character without its staff) and whether up and facing came out right.

    .venv/bin/python bench/props.py [--data data/posed500] [--count 12] [--length 1.0] [--models DIR]

Another revision's rigger on the same characters: `git worktree add /tmp/rev REV`, then the same
command with PYTHONPATH=/tmp/rev (its code and shipped models).
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np

from drive_core.evaluation.benchmark import detected_axes, load_trainset, read_sample
from drive_core.evaluation.real import joint_figures
from drive_core.data.props import with_staff
from drive_core.rigging.rigger import Rigger

STAFF_RADIUS = 0.012


def staff_direction(rng: np.random.Generator) -> np.ndarray:
    """(3,) a staff's direction: within ±35° of +Z about +Y, ±0.2 in y before normalising."""
    turn = rng.uniform(-0.6, 0.6)
    return np.array([np.sin(turn), rng.uniform(-0.2, 0.2), np.cos(turn)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/posed500")
    parser.add_argument("--count", type=int, default=12)
    parser.add_argument("--length", type=float, default=1.0)
    parser.add_argument("--models", default=None)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    data = Path(args.data)
    manifest = json.loads((data / "manifest.json").read_text())
    rows = load_trainset(data, progress=False).indices("val")[:args.count]
    rigger = Rigger.from_pretrained(args.models, threads=args.threads)
    rng = np.random.default_rng(0)
    out = []
    for row in rows:
        sample = read_sample(data / manifest["samples"][int(row)]["file"])
        skeleton = sample.skeleton
        hand = skeleton.positions[skeleton.index("J_Bip_R_Hand")].astype(np.float64)
        held = with_staff(sample.gaussians, hand, staff_direction(rng), args.length, STAFF_RADIUS, rng)
        result = rigger.rig(held, skin_points=held.means[:1], seed=0)
        figures = joint_figures(result.rig.skeleton, skeleton, sample.gaussians.means, 1.0, 0.03)
        out.append({"row": int(row), "body_iou": figures["body"]["iou"], "body_mje": figures["body_mje"],
                    "inside": figures["inside"], "axes": list(detected_axes(result.rotation)),
                    "axes_right": detected_axes(result.rotation) == ("+Y", "+Z")})
        print(json.dumps(out[-1]), flush=True)
    mean = {k: float(np.mean([r[k] for r in out])) for k in ("body_iou", "body_mje", "inside")}
    print(json.dumps({"machine": platform.machine(), "data": str(data), "characters": len(out), "length": args.length,
                      "mean": mean, "axes_right": int(sum(r["axes_right"] for r in out))}, indent=2))


if __name__ == "__main__":
    main()

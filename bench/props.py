"""Characters holding a long prop. Prints JSON.

Each of the first --count validation characters of a synthetic dataset (its canonical Gaussians
and skeleton, height 1) is given a staff in its right hand: --length of the height long, three
quarters of it in front of the hand, pointing within ±35° of +Z (seeded), a cylinder of 2,500
brown Gaussians of radius 0.012. The full rigger (orientation detected) rigs it; the report gives,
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
from drive_core.gaussians import Gaussians
from drive_core.rigging.rigger import Rigger
from drive_core.sh import SH_C0

STAFF_SPLATS = 2500
STAFF_RADIUS = 0.012
STAFF_RGB = np.array([0.45, 0.3, 0.15])


def with_staff(g: Gaussians, hand: np.ndarray, length: float, rng: np.random.Generator) -> Gaussians:
    """g (canonical, height 1) with a staff through `hand` (3,): `length` long, three quarters in
    front of the hand, its direction within ±35° of +Z about +Y and ±0.2 in y before normalising."""
    turn = rng.uniform(-0.6, 0.6)
    direction = np.array([np.sin(turn), rng.uniform(-0.2, 0.2), np.cos(turn)])
    direction /= np.linalg.norm(direction)
    across = np.cross(direction, [0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    up = np.cross(direction, across)
    along, around = rng.uniform(-0.25, 0.75, STAFF_SPLATS) * length, rng.uniform(0, 2 * np.pi, STAFF_SPLATS)
    points = hand + along[:, None] * direction + STAFF_RADIUS * (np.cos(around)[:, None] * across
                                                                 + np.sin(around)[:, None] * up)
    source = g.subset(rng.integers(0, len(g), STAFF_SPLATS))
    sh = np.zeros_like(source.sh)
    sh[:, 0] = (STAFF_RGB - 0.5) / SH_C0
    staff = source.replace(means=points.astype(np.float32), sh=sh,
                           log_scales=np.full((STAFF_SPLATS, 3), np.log(0.006), np.float32))
    return Gaussians.concat([g, staff])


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
        held = with_staff(sample.gaussians, hand, args.length, rng)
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

"""Where the secondary joints land on the bundled demo character. Prints JSON.

The demo (assets/demo/demo_character.ply, drive_core/data/demo_character.py) is built from
primitives of known colours: skin, hair, top, skirt, legs, shoes, eyes. Each predicted joint gets
the part of its nearest Gaussians (their base colours' nearest part colour, majority of
NEIGHBOURS); the report gives, per group, how many joints sit on each part, the share of hair
joints on hair, and the cloth chains (a cloth joint whose parent is not cloth starts one) whose
joints all sit on the skirt.

    .venv/bin/python bench/demo_parts.py [--models DIR] [--seeds 0 1 2] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from drive_core.data import demo_character as demo
from drive_core.io import load_gaussians
from drive_core.rigging.rigger import Rigger

REPO = Path(__file__).resolve().parents[1]
NEIGHBOURS = 8


def joint_parts(positions: np.ndarray, means: np.ndarray, colors: np.ndarray) -> list[str]:
    """positions (J, 3), Gaussian means (N, 3) and base colours (N, 3) -> the part name of each
    joint: the most common part among its NEIGHBOURS nearest Gaussians."""
    names = list(demo.PART_COLORS)
    part_of = demo.splat_parts(colors)
    _, near = cKDTree(means).query(positions, k=NEIGHBOURS)
    return [max(names, key=lambda n: np.count_nonzero(part_of[row] == n)) for row in np.atleast_2d(near)]


def report(rig, means: np.ndarray, colors: np.ndarray) -> dict:
    sk = rig.skeleton
    parts = joint_parts(sk.positions, means, colors)
    out = {}
    for group in ("hair", "cloth", "accessory"):
        idx = [i for i, g in enumerate(sk.groups) if g == group]
        counts: dict[str, int] = {}
        for i in idx:
            counts[parts[i]] = counts.get(parts[i], 0) + 1
        out[group] = {"joints": len(idx), "on_part": counts}
    hair = out["hair"]
    hair["share_on_hair"] = hair["on_part"].get("hair", 0) / hair["joints"] if hair["joints"] else None
    chains = _chains(sk, "cloth")
    out["cloth"]["chains"] = len(chains)
    out["cloth"]["chains_on_skirt"] = sum(all(parts[i] == "skirt" for i in c) for c in chains)
    return out


def _chains(sk, group: str) -> list[list[int]]:
    """Joint index lists, one per chain of `group` (root: a joint whose parent is in another group)."""
    chains = []
    for i, g in enumerate(sk.groups):
        if g == group and (sk.parents[i] < 0 or sk.groups[sk.parents[i]] != group):
            chain, stack = [], [i]
            while stack:
                j = stack.pop()
                chain.append(j)
                stack += [c for c in range(len(sk)) if sk.parents[c] == j and sk.groups[c] == group]
            chains.append(chain)
    return chains


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", help="models folder (default: the shipped ones)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    g = load_gaussians(REPO / "assets" / "demo" / "demo_character.ply")
    rigger = Rigger.from_pretrained(args.models, threads=args.threads)
    runs = {str(seed): report(rigger.rig(g, seed=seed).rig, g.means, g.base_colors) for seed in args.seeds}
    print(json.dumps({"machine": platform.machine(), "models": args.models or "shipped", "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

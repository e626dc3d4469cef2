"""VRoid-style names for predicted secondary joints, from their group, chain and depth.

| group | name |
|---|---|
| hair | J_Sec_Hair{depth}_{chain:02d} |
| cloth | J_Sec_{side}_Skirt{depth}_{chain:02d} |
| accessory (and any other) | J_Opt_{side}_Acc{depth}_{chain:02d} |

The accessory prefix is J_Opt_ (as in the training data's ears and tails), so
drive_core.skeleton.group_from_name reads every name back as its group.

A chain starts at a secondary joint whose parent is a body joint (or a joint of another group)
and follows one child at a time; where a joint has several children of its group, the one with
the deepest subtree (then the shortest bone) continues the chain and each other starts a new
chain (a branch). depth is
1 + the number of consecutive same-group ancestors, so a branch goes on counting from where it
leaves its chain. side is L (x > SIDE_EPS), R (x < −SIDE_EPS) or C, from the chain's first
joint. Chains are numbered from 1 per (group, side) by their first joint's angle about the
vertical axis through the body joint they hang from, starting at the front (+z) and turning
towards +x (the character's left), ties by height (higher first), then by index.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.rigging.bones import topological_order
from drive_core.rigging.gsdiff import BODY_COUNT
from drive_core.skeleton import GROUPS

#: |x| below which a chain counts as centred (canonical units).
SIDE_EPS = 0.02


def _template(group: str, side: str) -> str:
    if group == "hair":
        return "J_Sec_Hair{depth}_{chain:02d}"
    if group == "cloth":
        return f"J_Sec_{side}_Skirt" + "{depth}_{chain:02d}"
    return f"J_Opt_{side}_Acc" + "{depth}_{chain:02d}"


def _side(x: float) -> str:
    return "L" if x > SIDE_EPS else "R" if x < -SIDE_EPS else "C"


def secondary_names(parents: np.ndarray, groups: np.ndarray, positions: np.ndarray) -> list[str]:
    """parents (J,) (-1 for roots; any order without cycles), groups (J,) ints into GROUPS,
    positions (J, 3) canonical -> names of joints BODY_COUNT..J−1, in that order (unique)."""
    parents = np.asarray(parents, dtype=np.int64)
    groups = np.asarray(groups, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    j_count = len(parents)
    order = topological_order(parents)
    index = np.arange(j_count)
    continues = (index >= BODY_COUNT) & (parents >= BODY_COUNT) & (groups[np.maximum(parents, 0)] == groups)
    depth = np.zeros(j_count, dtype=np.int64)
    anchor = np.full(j_count, -1, dtype=np.int64)
    for j in order:
        p = parents[j]
        depth[j] = depth[p] + 1 if continues[j] else 1
        anchor[j] = j if j < BODY_COUNT else (anchor[p] if p >= 0 else -1)
    height = np.ones(j_count, dtype=np.int64)
    next_joint = np.full(j_count, -1, dtype=np.int64)
    for j in order[::-1]:
        if continues[j]:
            p = parents[j]
            height[p] = max(height[p], height[j] + 1)
    bone = np.linalg.norm(positions - positions[np.maximum(parents, 0)], axis=1)
    for j in order:  # the continuing child: deepest subtree, then shortest bone, then lowest index
        if continues[j]:
            p, n = parents[j], next_joint[parents[j]]
            if n < 0 or (height[j], -bone[j], -j) > (height[n], -bone[n], -n):
                next_joint[p] = j
    starts = [j for j in order if j >= BODY_COUNT and (not continues[j] or next_joint[parents[j]] != j)]

    chains: dict[str, list[tuple[tuple[float, float, int], list[int]]]] = {}
    for s in starts:
        chain = [s]
        while next_joint[chain[-1]] >= 0:
            chain.append(int(next_joint[chain[-1]]))
        x, y, z = positions[s]
        ax, _, az = positions[anchor[s]] if anchor[s] >= 0 else (0.0, 0.0, 0.0)
        angle = math.atan2(x - ax, z - az) % (2 * math.pi)
        template = _template(GROUPS[groups[s]], _side(x))
        chains.setdefault(template, []).append(((angle, -y, int(s)), chain))

    names = [""] * j_count
    for template, found in chains.items():
        for number, (_, chain) in enumerate(sorted(found), start=1):
            for j in chain:
                names[j] = template.format(depth=depth[j], chain=number)
    return names[BODY_COUNT:]

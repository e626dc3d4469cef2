"""Bone connection: the 25 body joints keep their semantic tree, and every secondary (hair,
cloth, accessory) joint is attached by Prim's minimum spanning tree grown from that tree,
with edge costs from joint distances and the predicted BoneFlow (paper §3.2).

Shapes: J joints (the first BODY_COUNT are the body joints in BODY_JOINTS order), P points.
Positions and flow are canonical (the character is 1 tall).
"""

from __future__ import annotations

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.rigging.gsdiff import BODY_COUNT
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, GROUPS

#: Weight of the flow-disagreement factor in the edge cost.
FLOW_WEIGHT = 4.0
#: Weight of the distance from the candidate parent to where the flow says the parent is.
#: Both weights were picked on 100 dataset rows (ground-truth joints, ground-truth flow with
#: and without per-point noise): the endpoint term matters most.
ENDPOINT_WEIGHT = 2.0
#: Added to an edge between incompatible groups (a character's height: a near-hard constraint
#: that still leaves an answer when nothing compatible exists).
GROUP_PENALTY = 1.0
#: Points whose flow stands in for a joint's when no point has that joint as its nearest.
FALLBACK_POINTS = 4

HAIR = GROUPS.index("hair")
_HEAD = BODY_JOINTS.index("J_Bip_C_Head")
_ENDS = [i for i, n in enumerate(BODY_JOINTS) if n.endswith("_End")]


def joint_flow(joints: np.ndarray, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """joints (J, 3), points (P, 3), flow (P, 3) -> (J, 3): the mean flow of the points whose
    nearest joint is j, or of the FALLBACK_POINTS points nearest to j when there are none."""
    d = np.linalg.norm(points[:, None, :] - joints[None, :, :], axis=-1)
    nearest = d.argmin(axis=1)
    counts = np.bincount(nearest, minlength=len(joints))
    sums = np.stack([np.bincount(nearest, weights=flow[:, a], minlength=len(joints)) for a in range(3)], axis=1)
    out = sums / np.maximum(counts, 1)[:, None]
    for j in np.flatnonzero(counts == 0):
        close = np.argsort(d[:, j])[:FALLBACK_POINTS]
        out[j] = flow[close].mean(axis=0)
    return out


def compatible(groups: np.ndarray) -> np.ndarray:
    """groups (J,) ints into GROUPS -> (J, J) bool [parent, child]: may `parent` carry `child`?

    A secondary joint may hang from a joint of its own group or from a body joint other than
    the *_End tips; hair from the head only."""
    j = len(groups)
    body = np.arange(j) < BODY_COUNT
    ok = groups[:, None] == groups[None, :]
    anchor = body.copy()
    anchor[_ENDS] = False
    ok |= anchor[:, None] & (groups[None, :] != HAIR)
    ok[_HEAD, groups == HAIR] = True
    return ok


def edge_costs(joints: np.ndarray, groups: np.ndarray, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """(J, J) cost [parent p, child c] of the bone p -> c:

        cost = |p − c| · (1 + FLOW_WEIGHT · (1 − cos(f_c, p − c)) / 2)
               + ENDPOINT_WEIGHT · |p − (c + f_c)|
               + GROUP_PENALTY · [p may not carry c (see `compatible`)]

    where f_c is joint_flow's mean predicted flow at c (which should point from c to its
    parent). The cosine term prefers parents in the flow's direction whatever its length; the
    endpoint term prefers the parent the flow actually reaches. A flow shorter than 1e-6 counts
    as cos = 0. The diagonal is +inf."""
    f = joint_flow(joints, points, flow)
    delta = joints[:, None, :] - joints[None, :, :]  # [p, c] = p − c
    dist = np.linalg.norm(delta, axis=-1)
    fn = np.linalg.norm(f, axis=-1)
    cos = np.einsum("pca,ca->pc", delta, f) / np.maximum(dist * fn[None, :], 1e-12)
    cos = np.where(fn[None, :] > 1e-6, cos, 0.0)
    endpoint = np.linalg.norm(joints[:, None, :] - (joints + f)[None, :, :], axis=-1)
    cost = dist * (1.0 + FLOW_WEIGHT * (1.0 - cos) / 2.0) + ENDPOINT_WEIGHT * endpoint
    cost += GROUP_PENALTY * ~compatible(groups)
    np.fill_diagonal(cost, np.inf)
    return cost


def connect(joints: np.ndarray, groups: np.ndarray, points: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Parents of all joints, in the input order.

    joints (J, 3) with J >= BODY_COUNT, groups (J,) ints into GROUPS, points (P, 3), flow (P, 3)
    -> parents (J,) int64. parents[:BODY_COUNT] is BODY_PARENTS; the secondary joints are added
    one at a time by Prim's algorithm from the body tree (rooted at the hips), each step taking
    the cheapest bone (in-tree parent, out-of-tree child).

    Prim runs on the column-reduced `edge_costs`: each child's costs minus its cheapest incoming
    cost (the first step of Edmonds' algorithm for directed trees). The costs are directed (the
    flow is the child's), and plain Prim would let a hair joint grab the already-attached root
    of the next strand (0.02 away) before its own chain's root (0.12 from the head) is in the
    tree; on reduced costs a joint is added when its best in-tree parent is nearly its best
    parent overall, so chains wait for their own joints (0.99 vs 0.89 of secondary parents
    right, ground-truth flow, 100 dataset rows).

    A secondary parent may come *after* its child: use topological_order and reindex_parents
    to get the parents-first order a rig needs."""
    joints = np.asarray(joints, dtype=np.float64)
    groups = np.asarray(groups, dtype=np.int64)
    if len(joints) < BODY_COUNT or groups.shape != (len(joints),):
        raise DriveValueError(f"connect needs at least {BODY_COUNT} joints with one group each")
    parents = np.full(len(joints), -1, dtype=np.int64)
    parents[:BODY_COUNT] = BODY_PARENTS
    if len(joints) == BODY_COUNT:
        return parents
    cost = edge_costs(joints, groups, np.asarray(points, np.float64), np.asarray(flow, np.float64))
    cost = cost - cost.min(axis=0, keepdims=True)
    best_parent = cost[:BODY_COUNT].argmin(axis=0)
    best = cost[best_parent, np.arange(len(joints))]
    best[:BODY_COUNT] = np.inf
    for _ in range(len(joints) - BODY_COUNT):
        c = int(best.argmin())
        parents[c] = best_parent[c]
        best[c] = np.inf
        out = np.flatnonzero(np.isfinite(best))
        closer = out[cost[c, out] < best[out]]
        best[closer], best_parent[closer] = cost[c, closer], c
    return parents


def topological_order(parents: np.ndarray) -> np.ndarray:
    """parents (J,) (-1 for roots, any order) -> order (J,) int64 with every parent before its
    children; stable: an order that already has parents first is returned unchanged. A cycle
    raises DriveValueError."""
    parents = np.asarray(parents, dtype=np.int64)
    state = np.zeros(len(parents), dtype=np.int8)  # 0 new, 1 on the path, 2 placed
    order: list[int] = []
    for start in range(len(parents)):
        path, j = [], start
        while j >= 0 and state[j] == 0:
            state[j] = 1
            path.append(j)
            j = int(parents[j])
        if j >= 0 and state[j] == 1:
            raise DriveValueError(f"joint hierarchy has a cycle through joint {j}")
        for k in reversed(path):
            state[k] = 2
            order.append(k)
    return np.array(order, dtype=np.int64)


def reindex_parents(parents: np.ndarray, order: np.ndarray) -> np.ndarray:
    """parents (J,) in the old order, order (J,) old indices -> the parents (J,) of the joints
    taken in `order`, as new indices (-1 kept)."""
    parents = np.asarray(parents, dtype=np.int64)
    new = np.empty(len(order), dtype=np.int64)
    new[order] = np.arange(len(order))
    p = parents[order]
    return np.where(p >= 0, new[np.maximum(p, 0)], -1)

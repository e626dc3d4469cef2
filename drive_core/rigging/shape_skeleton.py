"""A skeleton from the shape alone, for characters that are not humanoid (animals, fish, mechs):
the joints of a Reeb graph of geodesic distance over the splats' surface.

1. **Graph.** The opaque means (at most MAX_POINTS, a seeded subset) are joined to their
   NEIGHBOURS nearest means closer than MAX_EDGE of the size S (the largest extent of their
   bounds); the largest connected part is kept.
2. **Root.** The middle of the longest geodesic path (two farthest-point sweeps), so a body's
   centre roots the tree and head, tail and limbs hang from it.
3. **Bands.** Geodesic distance from the root cut into bands STEP · S wide. The connected parts
   of each band are the joints, at the mean of their points: across a limb or a tail the band
   is a ring, and its mean lies on the limb's axis.
4. **Bones.** A joint's parent is the part the shortest path from the root enters it from.
   Parts of fewer than MIN_SHARE of the points are dropped (their children go to their parent).

Nothing is learned, and geodesic distance does not depend on the axes, so the file's own frame is
used as it is. On the 9 real val nonhuman files (100k splats each) this scores all-joint IoU 5.9
against 1.9 for the humanoid GSDiff rig and 1.9 for the template (docs/results.md).
`shape_rig` skins it by distance (`drive rig --joints shape`).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights
from drive_core.rigging.inputs import MIN_OPACITY
from drive_core.rigging.skinning import distance_skin
from drive_core.skeleton import Skeleton

MAX_POINTS = 6000
NEIGHBOURS = 10
MAX_EDGE = 0.06
STEP = 0.06
MIN_SHARE = 0.003


def surface_graph(points: np.ndarray, size: float) -> tuple[np.ndarray, "coo_matrix"]:
    """points (N, 3) -> (the points of the largest connected part (M, 3), its symmetric kNN graph
    as a CSR matrix of edge lengths)."""
    tree = cKDTree(points)
    k = min(NEIGHBOURS, len(points) - 1)
    dist, near = tree.query(points, k + 1)
    rows, cols, length = np.repeat(np.arange(len(points)), k), near[:, 1:].ravel(), dist[:, 1:].ravel()
    keep = length < MAX_EDGE * size
    graph = coo_matrix((length[keep], (rows[keep], cols[keep])), shape=(len(points),) * 2).tocsr()
    graph = graph.maximum(graph.T)
    _, label = connected_components(graph, directed=False)
    part = np.flatnonzero(label == np.bincount(label).argmax())
    return points[part], graph[part][:, part]


def shape_skeleton(points: np.ndarray, step: float = STEP, seed: int = 0) -> Skeleton:
    """Gaussian means (N, 3) of one character -> a Skeleton (joints "Joint_000", ...; parents
    before children; group "body") in the same frame."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) < 16 or not np.isfinite(points).all():
        raise DriveValueError(f"cannot build a shape skeleton from {len(points)} points")
    if len(points) > MAX_POINTS:
        points = points[np.sort(np.random.default_rng(seed).choice(len(points), MAX_POINTS, replace=False))]
    size = float(np.ptp(points, axis=0).max())
    if size <= 0:
        raise DriveValueError("cannot build a shape skeleton: every point is at the same place")
    points, graph = surface_graph(points, size)

    far = int(np.argmax(dijkstra(graph, indices=0)))
    along, previous = dijkstra(graph, indices=far, return_predecessors=True)
    path = [int(np.argmax(along))]
    while path[-1] != far:
        path.append(int(previous[path[-1]]))
    root = min(path, key=lambda i: abs(along[i] - along[path[0]] / 2))
    geodesic, previous = dijkstra(graph, indices=root, return_predecessors=True)

    band = np.floor(geodesic / (step * size)).astype(np.int64)
    edges = graph.tocoo()
    same = band[edges.row] == band[edges.col]
    within = coo_matrix((np.ones(int(same.sum())), (edges.row[same], edges.col[same])), shape=graph.shape)
    _, part = connected_components(within, directed=False)
    parts = int(part.max()) + 1

    # a part's parent: where the shortest path from the root enters it (its nearest point's predecessor)
    entry = np.full(parts, -1)
    for i in np.argsort(geodesic, kind="stable"):
        if entry[part[i]] < 0:
            entry[part[i]] = i
    parent = np.array([part[previous[e]] if previous[e] >= 0 else -1 for e in entry])
    counts = np.bincount(part, minlength=parts)
    centres = np.stack([points[part == p].mean(axis=0) for p in range(parts)])

    kept = counts >= max(MIN_SHARE * len(points), 1)
    kept[part[root]] = True
    for p in range(parts):  # a dropped part's children hang from its nearest kept ancestor
        a = parent[p]
        while a >= 0 and not kept[a]:
            a = parent[a]
        parent[p] = a
    order = sorted(np.flatnonzero(kept), key=lambda p: (geodesic[entry[p]], p))
    index = {p: i for i, p in enumerate(order)}
    parents = np.array([index[parent[p]] if parent[p] >= 0 else -1 for p in order], dtype=np.int32)
    return Skeleton(tuple(f"Joint_{i:03d}" for i in range(len(order))), parents,
                    centres[order].astype(np.float32), ("body",) * len(order))


def shape_rig(g: Gaussians, skin_points: np.ndarray | None = None, source: str = "") -> Rig:
    """A Rig of `g` in its own coordinates: `shape_skeleton` of its opaque means and S_init's
    distance weights (`skinning.distance_skin`, measured in units of the character's size) of
    `skin_points` (M, 3; default g.means)."""
    opaque = g.means[g.opacities >= MIN_OPACITY]
    skeleton = shape_skeleton(opaque if len(opaque) >= 16 else g.means)
    points = g.means if skin_points is None else np.asarray(skin_points, dtype=np.float32)
    lo, hi = g.robust_bounds()
    scale = 1.0 / max(float(np.max(hi - lo)), 1e-9)
    index, weight = distance_skin(torch.from_numpy((points * scale).astype(np.float32)),
                                  torch.from_numpy((skeleton.positions * scale).astype(np.float32)),
                                  torch.from_numpy(skeleton.parents.astype(np.int64)))
    return Rig(skeleton, SkinWeights(points.astype(np.float32), index, weight), source=source)

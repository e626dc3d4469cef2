"""Skinning (paper sec. 3.2, eqs. 4-6): a distance-based initial estimate S_init over each point's
k nearest bones, a network that refines it from point and view features, its loss, and the
top-4 sparse rows the rig stores.

A weight belongs to a joint, and joint j's *bone* is the set of segments from j to each of its
children; a leaf joint's bone is the joint point itself (VRoid: upper-arm vertices weight
J_Bip_L_UpperArm, whose bone runs to the elbow). All geometry is in the canonical frame (height 1).

Shapes: N points, J joints, S bone segments, k candidate bones per point, m spatial neighbours,
C encoder channels, V = 4 views.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drive_core.rigging.features import (Encoded, inverse_distance_features, inverse_distance_weights, mlp_in_place,
                                        sample_view_features)
from drive_core.skeleton import BODY_PARENTS, GROUPS

#: Candidate bones per point. Over 64 val rows of anime2400 the 8 nearest bones (by the
#: skinning distance below) hold 98.3% of the ground-truth weight mass (4: 93.1%, 16: 99.7%).
K_CANDIDATES = 8
#: The skinning distance of a point to a bone segment a -> b is its Euclidean distance plus
#: OVERSHOOT_WEIGHT times how far the point lies beyond the segment's end b along the segment
#: (zero for a leaf's point). A point past the end of a bone is then nearer the bones that start
#: at that joint, where the ground truth puts its weight (without it such points tie between
#: the two bones): on 64 val rows this takes the best S_init L1 from 0.708 to 0.649 and the
#: nearest-bone L1 from 0.77-0.78 (by how ties break) to 0.724.
OVERSHOOT_WEIGHT = 1.0
#: S_init = softmax(-d / SIMILARITY_TEMPERATURE) over the candidates, d the skinning distance in
#: canonical units. Chosen by the L1 of S_init's top-4 rows over 64 val rows, scored as
#: drive_core.metrics does: tau 0.0025 -> 0.673, 0.0075 -> 0.649, 0.01 -> 0.654, 0.02 -> 0.713
#: (normalised inverse distance d^-p did worse in every setting tried).
SIMILARITY_TEMPERATURE = 0.0075
#: Candidate geometry (offsets, distances) is multiplied by this so typical values are O(1).
GEOMETRY_SCALE = 10.0
#: Weight lambda_2 of the smoothness term (eq. 6); CE and KL have weight 1.
SMOOTH_WEIGHT = 0.1
#: KL(prediction || target) is taken against the target plus this mass per candidate
#: (renormalised), so weight put where the ground truth has none costs a finite, large amount.
KL_SMOOTHING = 1e-3
#: nearest_bones bounds the distances of the points in each cube of side CANDIDATE_CELL
#: (canonical units) and measures CANDIDATE_BLOCK points at a time (neighbouring cubes) against
#: the bones that can be nearest there (candidate_bones); CANDIDATE_MARGIN widens the bound
#: against float rounding.
CANDIDATE_CELL = 0.03
CANDIDATE_BLOCK = 1024
CANDIDATE_MARGIN = 1e-5
#: Points scored per chunk in skin_points (bounds memory on large characters).
CHUNK = 8192
#: Per-candidate inputs of SkinNet: offset to the bone (3), offset to the joint (3), distance (1),
#: distance beyond the nearest candidate's (1), bone direction (3), group one-hot, log S_init (1).
CANDIDATE_FEATURES = 12 + len(GROUPS)


@dataclass(frozen=True)
class Candidates:
    """Each point's k nearest bones, nearest first. index (N, k) long joint indices; distance
    (N, k) skinning distance (see OVERSHOOT_WEIGHT); offset (N, k, 3) from the point to the
    nearest point of the bone; joint_offset (N, k, 3) from the point to the joint; direction
    (N, k, 3) unit direction of the bone's nearest segment (zero for a leaf joint's point)."""

    index: torch.Tensor
    distance: torch.Tensor
    offset: torch.Tensor
    joint_offset: torch.Tensor
    direction: torch.Tensor


def bone_segments(parents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """parents (J,) (-1 for a root) -> (start (S,), end (S,)) long joint indices of every bone
    segment: (j, c) for each child c of j, then (j, j) for each leaf j. start is the owning joint."""
    parents = torch.as_tensor(parents).long()
    child = torch.nonzero(parents >= 0)[:, 0]
    has_child = torch.zeros(len(parents), dtype=torch.bool)
    has_child[parents[child]] = True
    leaf = torch.nonzero(~has_child)[:, 0]
    return torch.cat([parents[child], leaf]), torch.cat([child, leaf])


def _segment_distances(points: torch.Tensor, joints: torch.Tensor, start: torch.Tensor, end: torch.Tensor,
                       overshoot: float) -> tuple[torch.Tensor, torch.Tensor]:
    """points (N, 3), joints (J, 3), segments start (S,) -> end (S,) joint indices ->
    (distance (N, S) float32 skinning distance with weight `overshoot` (see OVERSHOOT_WEIGHT),
    t (N, S) float32 parameter of each segment's nearest point a + t (b - a)).

    t = clip(u, 0, 1) with u = (p - a).(b - a) / |b - a|^2 (u = 0 for a zero-length segment); the
    squared distance |w|^2 - 2 t w.(b - a) + t^2 |b - a|^2, w = p - a, is built from two (N, 5) x
    (5, S) products of augmented rows ((p, 1, |p|^2): w.(b - a) = p.(b - a) - a.(b - a) and |w|^2 =
    |p|^2 - 2 p.a + |a|^2; float64 throughout against cancellation), so no (N, S, 3) array is
    formed, and updated in place; the overshoot is max(u - 1, 0) |b - a|."""
    a, ab = joints[start].double(), (joints[end] - joints[start]).double()
    p = points.double()
    rows = torch.cat([p, torch.ones(len(p), 1, dtype=p.dtype), (p * p).sum(-1, keepdim=True)], dim=1)
    length2 = (ab * ab).sum(-1)
    zero = torch.zeros(len(ab), 1, dtype=ab.dtype)
    along = rows @ torch.cat([ab, -(a * ab).sum(-1, keepdim=True), zero], dim=1).T
    squared = rows @ torch.cat([-2.0 * a, (a * a).sum(-1, keepdim=True), torch.ones_like(zero)], dim=1).T
    u = along * torch.where(length2 > 0, 1.0 / length2.clamp_min(1e-24), 0.0)
    t = u.clamp(0.0, 1.0)
    correction = (t * length2).sub_(along, alpha=2.0).mul_(t)  # t^2 |b - a|^2 - 2 t w.(b - a)
    distance = squared.add_(correction).clamp_min_(0.0).sqrt_()
    if overshoot:
        distance.add_(u.sub_(1.0).clamp_min_(0.0).mul_(length2.sqrt()), alpha=overshoot)
    return distance.float(), t.float()


def _per_joint_nearest(start: torch.Tensor, values: torch.Tensor, joints: int) -> tuple[torch.Tensor, torch.Tensor]:
    """values (N, S) over segments owned by start (S,) -> (minimum (N, joints) per owning joint,
    inf for a joint owning none; segment (N, joints) long: the lowest-numbered segment reaching
    it, S for none)."""
    owner = start.expand(len(values), -1)
    minimum = torch.full((len(values), joints), torch.inf).scatter_reduce_(1, owner, values, "amin")
    number = torch.where(values == minimum.gather(1, owner), torch.arange(values.shape[1]), values.shape[1])
    segment = torch.full_like(minimum, values.shape[1], dtype=torch.long)
    return minimum, segment.scatter_reduce_(1, owner, number, "amin")


def bone_distances(points: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor,
                   overshoot: float = 0.0) -> torch.Tensor:
    """points (N, 3), joints (J, 3), parents (J,) -> (N, J) float32 distance of each point to each
    joint's bone (its nearest segment); overshoot > 0 gives the skinning distance instead (see
    OVERSHOOT_WEIGHT)."""
    points, joints = torch.as_tensor(points).float(), torch.as_tensor(joints).float()
    start, end = bone_segments(parents)
    distance, _ = _segment_distances(points, joints, start, end, overshoot)
    return _per_joint_nearest(start, distance, len(joints))[0]


def nearest_body_bones(points: np.ndarray, body: np.ndarray) -> np.ndarray:
    """points (N, 3), body joints (25, 3) in BODY_JOINTS order -> (N,) int64: the body joint whose
    bone (to its children; a leaf: its own point) each point is nearest to."""
    distances = bone_distances(torch.as_tensor(np.asarray(points, np.float32)), torch.as_tensor(body),
                               torch.tensor(BODY_PARENTS))
    return distances.argmin(dim=1).numpy()


def nearest_bones(points: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor,
                  k: int = K_CANDIDATES) -> Candidates:
    """The min(k, J) nearest bones, by skinning distance (OVERSHOOT_WEIGHT), of each point (N, 3)
    of a skeleton joints (J, 3), parents (J,); ties go to the lower joint index, and a bone's
    nearest segment is its lowest-numbered one (bone_segments) at the least distance.

    Only bones that can be among a point's k nearest are measured: the points are put in
    CANDIDATE_CELL cubes, in cube order, and each CANDIDATE_BLOCK of them is measured against
    the segments of the bones that candidate_bones keeps for its cubes."""
    points, joints = torch.as_tensor(points).float(), torch.as_tensor(joints).float()
    n, k = len(points), min(k, len(joints))
    if n == 0:
        empty = torch.zeros((0, k, 3))
        return Candidates(torch.zeros((0, k), dtype=torch.long), torch.zeros((0, k)), empty, empty, empty)
    start, end = bone_segments(parents)
    cell, centres, radius = candidate_cells(points)
    # kept[c, s]: segment s may serve a point of cube c; a block's cubes are a run of cube numbers
    kept = candidate_bones(centres, radius, joints, start, end, k)[:, start]
    runs = torch.cat([torch.zeros(1, len(start), dtype=torch.long), kept.long().cumsum(0)])
    order = torch.argsort(cell, stable=True)
    index, segment = torch.empty((n, k), dtype=torch.long), torch.empty((n, k), dtype=torch.long)
    distance, t = torch.empty((n, k)), torch.empty((n, k))
    for s in range(0, n, CANDIDATE_BLOCK):
        rows = order[s:s + CANDIDATE_BLOCK]
        first, last = cell[rows[0]], cell[rows[-1]]
        used = torch.nonzero(runs[last + 1] > runs[first])[:, 0]
        owners, owner = torch.unique(start[used], return_inverse=True)  # ascending: ties keep joint order
        d, along = _segment_distances(points[rows], joints, start[used], end[used], OVERSHOOT_WEIGHT)
        minimum, nearest = _per_joint_nearest(owner, d, len(owners))
        distance[rows], local = torch.topk(minimum, k, dim=1, largest=False)
        chosen = nearest.gather(1, local)  # each candidate's segment, as a column of d
        index[rows], segment[rows], t[rows] = owners[local], used[chosen], along.gather(1, chosen)
    a, ab = joints[start[segment]], joints[end[segment]] - joints[start[segment]]
    foot = a + t[..., None] * ab
    direction = ab / ab.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return Candidates(index=index, distance=distance, offset=foot - points[:, None],
                      joint_offset=joints[index] - points[:, None], direction=direction)


def candidate_cells(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The CANDIDATE_CELL cubes holding points (N, 3) -> (cell (N,) long: each point's cube,
    numbered in the order of (x, y, z) cube coordinates; centres (C, 3) float64: the mean of a
    cube's points; radius (C,) float64: the farthest of its points from that centre)."""
    cube = torch.floor(points.double() / CANDIDATE_CELL).long()
    cube -= cube.min(0).values
    span = cube.max(0).values + 1
    unique, cell = torch.unique((cube[:, 0] * span[1] + cube[:, 1]) * span[2] + cube[:, 2], return_inverse=True)
    counts = torch.bincount(cell, minlength=len(unique)).double()
    centres = torch.zeros(len(unique), 3, dtype=torch.float64).index_add_(0, cell, points.double()) / counts[:, None]
    reach = (points.double() - centres[cell]).norm(dim=-1)
    return cell, centres, torch.zeros(len(unique), dtype=torch.float64).scatter_reduce_(0, cell, reach, "amax")


def candidate_bones(centres: torch.Tensor, radius: torch.Tensor, joints: torch.Tensor, start: torch.Tensor,
                    end: torch.Tensor, k: int) -> torch.Tensor:
    """(C, J) bool: the joints whose bone (segments start (S,) -> end (S,)) can be among the k
    nearest of a point within radius (C,) of a centre (C, 3). The skinning distance d is
    (1 + OVERSHOOT_WEIGHT)-Lipschitz and at least the Euclidean distance e, so within r of c
    every d_j lies in [e_j(c) - r, d_j(c) + (1 + OVERSHOOT_WEIGHT) r]: a joint whose lower bound
    passes the k-th smallest upper bound has k joints nearer at every such point."""
    e, _ = _segment_distances(centres, joints, start, end, 0.0)
    d, _ = _segment_distances(centres, joints, start, end, OVERSHOOT_WEIGHT)
    r = radius.double()[:, None]
    owner = start.expand(len(centres), -1)
    unset = torch.full((len(centres), len(joints)), torch.inf, dtype=torch.float64)
    lower = unset.clone().scatter_reduce_(1, owner, e - r, "amin")
    upper = unset.scatter_reduce_(1, owner, d + (1.0 + OVERSHOOT_WEIGHT) * r, "amin")
    kth = torch.topk(upper, k, dim=1, largest=False).values[:, -1:]
    return lower <= kth + CANDIDATE_MARGIN


def log_similarity(distance: torch.Tensor) -> torch.Tensor:
    """skinning distance (N, k) to the candidate bones -> log S_init (N, k) = log softmax(-d / tau)."""
    return torch.log_softmax(-distance / SIMILARITY_TEMPERATURE, dim=-1)


def initial_weights(points: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor,
                    k: int = K_CANDIDATES) -> tuple[torch.Tensor, torch.Tensor]:
    """S_init over each point's k nearest bones: points (N, 3), joints (J, 3), parents (J,) ->
    (index (N, k') int64 joints nearest first, s_init (N, k') float32 rows summing to 1),
    k' = min(k, J)."""
    c = nearest_bones(points, joints, parents, k)
    return c.index, log_similarity(c.distance).exp()


def distance_skin(points: torch.Tensor, joints: torch.Tensor, parents: torch.Tensor,
                  chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """S_init's top-4 rows, no network: points (N, 3), joints (J, 3), parents (J,) -> joint_index
    (N, 4) int32 and joint_weight (N, 4) float32 (rows sum to 1), `chunk` points at a time."""
    index, weight = np.zeros((len(points), 4), np.int32), np.zeros((len(points), 4), np.float32)
    for s in range(0, len(points), chunk):
        j, w = top4(*initial_weights(points[s:s + chunk], joints, parents))
        index[s:s + chunk], weight[s:s + chunk] = j.numpy(), w.numpy()
    return index, weight


def candidate_targets(index: torch.Tensor, skin_index: torch.Tensor, skin_weight: torch.Tensor) -> torch.Tensor:
    """Ground-truth weight on each candidate: index (N, k) candidate joints, skin_index (N, 4) and
    skin_weight (N, 4) the ground-truth rows -> (N, k) rows summing to 1. Ground-truth weight on
    joints outside the candidates is dropped and the rest renormalised (the k nearest bones
    hold 98.3% of it); a row with none on any candidate is all zero and the loss skips it."""
    same = index[:, :, None] == skin_index[:, None, :].long()
    mass = (same * skin_weight[:, None, :].float()).sum(-1)
    total = mass.sum(-1, keepdim=True)
    return torch.where(total > 0, mass / total.clamp_min(1e-12), torch.zeros_like(mass))


def point_features(enc: Encoded, points: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Per-point inputs of SkinNet for any points (B, Q, 3) canonical with view coordinates
    uv (B, V, Q, 2): the encoder's point features at the sampled means, carried to each point by
    inverse-distance interpolation (paper eq. 2), and the view features sampled at the point
    -> (B, Q, C·(1 + V))."""
    carried = inverse_distance_features(points, enc.points, enc.point_features)
    return torch.cat([carried, sample_view_features(enc.view_maps, uv)], dim=-1)


class SkinNet(nn.Module):
    """f_s of eq. 4: scores each (point, candidate bone) pair; the weights are softmax(logits).

    Per-point features are projected once per point; each candidate adds a projection of its
    geometry, group and log S_init, and a small MLP turns the sum into a correction of
    log S_init (zero at initialisation, so an untrained net reproduces S_init).

    forward(features (N, C·(1+V)), candidates, groups (N, k) long into GROUPS, log_init (N, k))
    -> logits (N, k); score_candidates(self.point(features) (N, width), candidates, groups,
    log_init) is the same with the per-point projection already made (see PointProjection)."""

    def __init__(self, channels: int = 96, views: int = 4, width: int = 64, hidden: int = 32, k: int = K_CANDIDATES):
        super().__init__()
        self.k = k
        self.point = nn.Sequential(nn.Linear(channels * (1 + views), width), nn.LayerNorm(width))
        self.candidate = nn.Linear(CANDIDATE_FEATURES, width)
        self.score = nn.Sequential(nn.GELU(), nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, 1))
        nn.init.zeros_(self.score[-1].weight)
        nn.init.zeros_(self.score[-1].bias)

    def forward(self, features: torch.Tensor, candidates: Candidates, groups: torch.Tensor,
                log_init: torch.Tensor) -> torch.Tensor:
        return self.score_candidates(self.point(features), candidates, groups, log_init)

    def score_candidates(self, point: torch.Tensor, candidates: Candidates, groups: torch.Tensor,
                         log_init: torch.Tensor) -> torch.Tensor:
        c = candidates
        geometry = torch.cat([
            c.offset * GEOMETRY_SCALE, c.joint_offset * GEOMETRY_SCALE, c.distance[..., None] * GEOMETRY_SCALE,
            (c.distance - c.distance[:, :1])[..., None] * GEOMETRY_SCALE, c.direction,
            F.one_hot(groups.long(), len(GROUPS)).float(), log_init.clamp_min(-20.0)[..., None] / 10.0], dim=-1)
        h = self.candidate(geometry).add_(point[:, None, :])
        return log_init + mlp_in_place(self.score, h).squeeze(-1)


class PointProjection:
    """A per-point projection `point(point_features(enc, points, uv))` of one character (B = 1),
    where `point` is nn.Sequential(Linear, LayerNorm) (SkinNet's and PartNet's), rearranged by
    linearity: the projection's weights are applied once to the encoded points' features (P, C)
    and to the view maps' cells (V·h·w, C), and each point then sums `width`-channel rows of that
    one table: its 8 inverse-distance-weighted encoded points and, per view, the 4 cells of its
    bilinear sample (grid_sample's align_corners=False with border padding, done as table rows:
    one embedding_bag instead of a grid_sample over the small maps). The same values up to float
    rounding.

    __call__(points (N, 3) canonical, uv (V, N, 2)) -> (N, width)."""

    def __init__(self, point: nn.Sequential, enc: Encoded):
        linear, self.norm = point
        c, (v, _, self.h, self.w) = enc.point_features.shape[-1], enc.view_maps.shape[1:]
        weight = linear.weight  # (width, C·(1 + V)): the carried features' C columns, then each view's C
        self.points, self.bias = enc.points, linear.bias
        cells = torch.einsum("ovc,vchw->vhwo", weight[:, c:].reshape(-1, v, c), enc.view_maps[0])
        self.table = torch.cat([enc.point_features[0] @ weight[:, :c].T, cells.reshape(-1, len(self.bias))])

    def __call__(self, points: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        index, w = inverse_distance_weights(points[None], self.points)
        cell, cell_w = self._bilinear_cells(uv)
        rows = torch.cat([index[0], cell + len(self.points[0])], dim=1)
        carried = F.embedding_bag(rows, self.table, per_sample_weights=torch.cat([w[0], cell_w], dim=1), mode="sum")
        return self.norm(carried + self.bias)

    def _bilinear_cells(self, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uv (V, N, 2) in grid_sample's [-1, 1] -> (cells (N, 4·V) long into the V·h·w map cells,
        weights (N, 4·V)): each view's 4 bilinear taps, coordinates clamped to the map (border)."""
        v, n = uv.shape[:2]
        size = torch.tensor([self.w, self.h], dtype=uv.dtype)
        pixel = torch.minimum(((uv + 1.0) * size - 1.0) * 0.5, size - 1.0).clamp_min(0.0)  # (V, N, 2) x, y
        low = pixel.floor()
        frac = pixel - low
        low = low.long()
        high = torch.minimum(low + 1, (size - 1).long())  # a tap past the edge has weight 0
        x, y = (low[..., 0], high[..., 0]), (low[..., 1], high[..., 1])
        wx, wy = (1.0 - frac[..., 0], frac[..., 0]), (1.0 - frac[..., 1], frac[..., 1])
        base = (torch.arange(v) * (self.h * self.w))[:, None]
        cells = torch.stack([base + y[j] * self.w + x[i] for j in (0, 1) for i in (0, 1)], dim=-1)  # (V, N, 4)
        weights = torch.stack([wy[j] * wx[i] for j in (0, 1) for i in (0, 1)], dim=-1)
        return cells.permute(1, 0, 2).reshape(n, 4 * v), weights.permute(1, 0, 2).reshape(n, 4 * v)


def smoothness(weights: torch.Tensor, index: torch.Tensor, neighbours: torch.Tensor) -> torch.Tensor:
    """Eq. 5: mean over points i and their neighbours j of ||S_i - S_j||_2, the rows taken over
    all joints. weights (N, k) on candidates index (N, k); neighbours (N, m) point indices.
    ||S_i - S_j||^2 = |S_i|^2 + |S_j|^2 - 2 S_i.S_j, with S_i.S_j read from S_i scattered over
    the joints at j's candidates (O(N m k), not O(N m k^2))."""
    w_j, i_j = weights[neighbours], index[neighbours]
    dense = torch.zeros(len(weights), int(index.max()) + 1).scatter(1, index, weights)
    dot = (dense.gather(1, i_j.flatten(1)).view_as(w_j) * w_j).sum(-1)
    sq = (weights * weights).sum(-1)[:, None] + (w_j * w_j).sum(-1) - 2.0 * dot
    return (sq.clamp_min(0.0) + 1e-6).sqrt().mean()


def skin_loss(logits: torch.Tensor, index: torch.Tensor, target: torch.Tensor,
              neighbours: torch.Tensor) -> torch.Tensor:
    """Eq. 6: L_ce + L_kl + SMOOTH_WEIGHT · L_smooth for logits (N, k) over candidates index (N, k),
    target (N, k) from candidate_targets, neighbours (N, m) point indices -> scalar.

    L_ce = -sum_k t log p (mass-covering: every ground-truth bone gets weight); L_kl =
    KL(p || t~) with t~ the target plus KL_SMOOTHING per candidate (mode-seeking: weight on
    bones the ground truth leaves out is punished, which precision and the L1 count). Both are
    minimal at p = t and averaged over points whose target is not empty; L_smooth (eq. 5)
    covers every point."""
    log_p = torch.log_softmax(logits, dim=-1)
    valid = (target.sum(-1) > 0).float()
    count = valid.sum().clamp_min(1.0)
    ce = -((target * log_p).sum(-1) * valid).sum() / count
    smoothed = (target + KL_SMOOTHING) / (1.0 + KL_SMOOTHING * target.shape[-1])
    p = log_p.exp()
    kl = ((p * (log_p - smoothed.log())).sum(-1) * valid).sum() / count
    return ce + kl + SMOOTH_WEIGHT * smoothness(p, index, neighbours)


def top4(index: torch.Tensor, weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sparse rows from weights (N, k) on candidates index (N, k): the 4 heaviest, renormalised ->
    (joint_index (N, 4) long, joint_weight (N, 4) float32); slots left without weight (k < 4, or
    an underflowed weight) are joint 0 with weight 0."""
    w, slot = torch.topk(weight, min(4, weight.shape[1]), dim=1)
    pad = 4 - w.shape[1]
    w, j = F.pad(w, (0, pad)), F.pad(index.gather(1, slot), (0, pad))
    return torch.where(w > 0, j, torch.zeros_like(j)), (w / w.sum(1, keepdim=True)).float()


@torch.no_grad()
def skin_points(model: SkinNet, enc: Encoded, joints: torch.Tensor, parents: torch.Tensor, groups: torch.Tensor,
                points: torch.Tensor, uv: torch.Tensor, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """Top-4 skin rows for every given point, not only the sampled means.

    model: a trained SkinNet; enc: the encoders' output for one character (B = 1); joints
    (J, 3) canonical, parents (J,), groups (J,) indices into GROUPS; points (N, 3) canonical;
    uv (V, N, 2) their view coordinates in [-1, 1]. Returns joint_index (N, 4) int32 (< J) and
    joint_weight (N, 4) float32 (rows sum to 1), as drive_core.rig.SkinWeights stores them.
    Points are processed `chunk` at a time, neighbours together (in the order of their
    CANDIDATE_CELL cubes: each chunk then spans few cubes, and nearest_bones measures fewer bones).
    With T > 1 torch threads the chunks run on T threads of one torch thread each: most of a
    chunk's operations are too small for torch to split across threads (100k points: 0.75 s
    against 1.0 s on 2 threads, the same rows)."""
    joints, groups = torch.as_tensor(joints).float(), torch.as_tensor(groups).long()
    points, uv = torch.as_tensor(points).float(), torch.as_tensor(uv).float()
    index, weight = np.zeros((len(points), 4), np.int32), np.zeros((len(points), 4), np.float32)
    if len(points) == 0:
        return index, weight
    project = PointProjection(model.point, enc)
    order = torch.argsort(candidate_cells(points)[0], stable=True)

    @torch.no_grad()  # the decorator's grad mode is the calling thread's only
    def skin_chunk(s: int) -> None:
        rows = order[s:s + chunk]
        p = points[rows]
        c = nearest_bones(p, joints, parents, model.k)
        log_init = log_similarity(c.distance)
        probs = torch.softmax(model.score_candidates(project(p, uv[:, rows]), c, groups[c.index], log_init), dim=-1)
        j, w = top4(c.index, probs)
        index[rows.numpy()], weight[rows.numpy()] = j.numpy(), w.numpy()

    starts, threads = range(0, len(points), chunk), torch.get_num_threads()
    if threads == 1 or len(starts) == 1:
        for s in starts:
            skin_chunk(s)
        return index, weight
    torch.set_num_threads(1)
    try:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(skin_chunk, starts))
    finally:
        torch.set_num_threads(threads)
    return index, weight

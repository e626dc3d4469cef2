"""One secondary skeleton from many GSDiff samples, chosen to maximise the expected joint IoU.

The secondary model's samples disagree: a hair tip one sample places, another leaves out. Their
consensus is found in three steps:

1. **Clusters.** The slots of all samples whose existence channel is on are pooled and grouped
   densest first: the slot with most neighbours within `distance` seeds a cluster of the unused
   slots around it, whose mean is moved once to the mean of the unused slots around itself (a
   mean-shift step, so a seed at a cluster's edge does not cut it in two). Clusters whose centre
   lies farther than `surface_gap` from every sampled point are dropped.
2. **Probabilities.** A cluster's probability p is the share of samples with a slot in it.
3. **Expected IoU.** The joint IoU (metrics: 2·matched / (predicted + true), the F1 of the
   matching) is maximised in expectation: with the clusters sorted by p, keeping the top k
   expects 2·Σ_top-k p / (k + Σ p) (the true joints number Σ p on average), so the k that
   maximises it is kept. Predicting no joint at all scores 1 exactly when the character has
   none, which is expected with the share of samples that have no joint; that wins when it is
   larger.

A fixed support threshold (keep clusters of at least 12 of 32 samples' slots)
treats a character whose samples agree on every joint like one whose samples scatter; the
expected-IoU rule keeps fewer joints where the model is unsure. On all 200 validation characters
of the shipped model it scores 0.528 secondary IoU against 0.515 for the fixed threshold (18 of
48 samples' slots, the same share; 21: 0.515) on the same 48 samples at 4 steps
(docs/results.md#sampler-settings-validation-split).

**Density** D in [0, 1] moves the cut along the clusters sorted by p. Adding the next cluster
raises 2·S_k / (k + Σ p) exactly when its p exceeds half the current value, so the expected-IoU
choice is the set of clusters with p at or above a threshold τ₀ (the smallest chosen p). D = 0.5
is that choice; below it the threshold rises linearly to τ = 1 at D = 0 (joints every sample
agrees on); above it it falls linearly to 0 at D = 1 (every cluster some sample proposed).
Because the kept set at D is the default set intersected with {p ≥ τ(D)} below 0.5 and united
with it above, and τ(D) never rises with D, the kept sets are nested: the joint count can only
grow with D, for every character, by construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import torch
from scipy.spatial import cKDTree

from drive_core.errors import DriveValueError

#: The density that reproduces the expected-IoU choice (what `density=None` means).
DEFAULT_DENSITY = 0.5


def density_clusters(positions: np.ndarray, distance: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """positions (N, 3) -> (centres (C, 3), member indices per cluster): densest seeds first,
    each cluster's centre moved once to the mean of the unused points within `distance`."""
    if len(positions) == 0:
        return np.zeros((0, 3)), []
    tree = cKDTree(positions)
    density = tree.query_ball_point(positions, distance, return_length=True)
    unused = np.ones(len(positions), dtype=bool)
    centres, members = [], []
    for seed in np.argsort(-density, kind="stable"):
        if not unused[seed]:
            continue
        near = np.array(tree.query_ball_point(positions[seed], distance, return_sorted=True), dtype=np.int64)
        centre = positions[near[unused[near]]].mean(axis=0)
        around = np.array(tree.query_ball_point(centre, distance), dtype=np.int64)
        around = around[unused[around]]
        member = np.union1d(around, [seed])
        if len(around):
            centre = positions[around].mean(axis=0)
        unused[member] = False
        centres.append(centre)
        members.append(member)
    return np.stack(centres), members


def expected_iou_choice(p: np.ndarray, p_empty: float) -> np.ndarray:
    """Cluster probabilities p (C,) and the probability of no joint at all -> the indices kept:
    the top k by p that maximise 2·Σ_top-k p / (k + Σ p), or none when p_empty beats that."""
    if len(p) == 0 or p.sum() <= 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(-p, kind="stable")
    k = np.arange(1, len(p) + 1)
    expected = 2.0 * np.cumsum(p[order]) / (k + p.sum())
    best = int(np.argmax(expected))
    if p_empty > expected[best]:
        return np.zeros(0, dtype=np.int64)
    return order[:best + 1]


@dataclass(frozen=True)
class Clusters:
    """One character's consensus candidates, in the order of the pooled slots' density seeds.

    centres (C, 3) float64 canonical; p (C,) float64: the share of samples with a slot in the
    cluster; groups (C,) int64 group indices (the cluster's most common slot group); chosen (C,)
    bool: the expected-IoU choice."""

    centres: np.ndarray
    p: np.ndarray
    groups: np.ndarray
    chosen: np.ndarray

    def __len__(self) -> int:
        return len(self.p)

    def subset(self, keep: np.ndarray) -> "Clusters":
        """The clusters where `keep` (C,) bool is set, the expected-IoU choice made again among them."""
        p = self.p[keep]
        chosen = np.zeros(len(p), dtype=bool)
        chosen[expected_iou_choice(p, 0.0)] = True
        return Clusters(self.centres[keep], p, self.groups[keep], chosen)


def sample_clusters(positions: np.ndarray, groups: np.ndarray, exists: np.ndarray, points: np.ndarray,
                    distance: float, surface_gap: float, group_count: int) -> Clusters:
    """R samples of one character -> their Clusters (those near the surface).

    positions (R, S, 3) canonical, groups (R, S) int, exists (R, S) bool per slot; points (P, 3)
    canonical, the sampled surface."""
    positions, groups, exists = np.asarray(positions), np.asarray(groups), np.asarray(exists, dtype=bool)
    r = positions.shape[0]
    pos = positions[exists].astype(np.float64)
    sample = np.broadcast_to(np.arange(r)[:, None], exists.shape)[exists]
    grp = groups[exists]
    centres, members = density_clusters(pos, distance)
    if len(centres):
        keep = np.nonzero(cKDTree(np.asarray(points)).query(centres)[0] < surface_gap)[0]
    else:
        keep = np.zeros(0, dtype=np.int64)
    samples_in = [np.unique(sample[members[c]]) for c in keep]
    p = np.array([len(s) / r for s in samples_in], dtype=np.float64)
    with_joints = np.unique(np.concatenate(samples_in)) if samples_in else np.zeros(0)
    chosen = np.zeros(len(keep), dtype=bool)
    chosen[expected_iou_choice(p, 1.0 - len(with_joints) / max(r, 1))] = True
    out_groups = np.array([np.bincount(grp[members[c]], minlength=group_count).argmax() for c in keep],
                          dtype=np.int64)
    return Clusters(centres[keep].reshape(-1, 3), p, out_groups, chosen)


def density_threshold(default_threshold: float, density: float) -> float:
    """The probability a cluster needs at `density` in [0, 1], given the expected-IoU choice's
    smallest p (`default_threshold`): 1 at D = 0, default_threshold at D = 0.5, 0 at D = 1,
    linear in between, never rising with D."""
    if density <= DEFAULT_DENSITY:
        return default_threshold + (1.0 - default_threshold) * (1.0 - density / DEFAULT_DENSITY)
    return default_threshold * (1.0 - density) / (1.0 - DEFAULT_DENSITY)


def density_choice(clusters: Clusters, density: float | None | Mapping[str, float | None],
                   group_names: tuple[str, ...]) -> np.ndarray:
    """(C,) bool: the clusters kept at `density` (see the module docstring): one D for every
    group, None for the expected-IoU choice, or {group name: D or None} (groups not named keep
    the expected-IoU choice). group_names: the names of the group indices."""
    per_group = density if isinstance(density, Mapping) else {name: density for name in group_names}
    unknown = set(per_group) - set(group_names)
    if unknown:
        raise DriveValueError(f"unknown group {sorted(unknown)[0]!r}: use {', '.join(group_names)}")
    if len(clusters) == 0:
        return np.zeros(0, dtype=bool)
    tau0 = float(clusters.p[clusters.chosen].min()) if clusters.chosen.any() else float(clusters.p.max())
    keep = clusters.chosen.copy()
    for g, name in enumerate(group_names):
        d = per_group.get(name)
        if d is None or d == DEFAULT_DENSITY:
            continue
        if not 0.0 <= d <= 1.0:
            raise DriveValueError(f"density {d!r} for {name} is outside [0, 1]")
        mine = clusters.groups == g
        above = clusters.p >= density_threshold(tau0, float(d))
        keep[mine] = (keep & above)[mine] if d < DEFAULT_DENSITY else (keep | above)[mine]
    return keep


def ordered_choice(clusters: Clusters, keep: np.ndarray) -> np.ndarray:
    """Indices of the kept clusters, most probable first (ties in cluster order)."""
    order = np.argsort(-clusters.p, kind="stable")
    return order[keep[order]]


def consensus_joints(positions: torch.Tensor, groups: torch.Tensor, exists: torch.Tensor, points: torch.Tensor,
                     distance: float, surface_gap: float, group_count: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One character's R samples -> (joint positions (K, 3), group indices (K,)): the
    expected-IoU choice of `sample_clusters`, most probable first.

    positions (R, S, 3) canonical, groups (R, S) int, exists (R, S) bool per slot; points (P, 3)
    canonical, the sampled surface. A joint's group is its cluster's most common slot group."""
    clusters = sample_clusters(positions.numpy(), groups.numpy(), exists.numpy(), points.numpy(), distance,
                               surface_gap, group_count)
    chosen = ordered_choice(clusters, clusters.chosen)
    return (torch.as_tensor(clusters.centres[chosen].reshape(-1, 3), dtype=positions.dtype),
            torch.as_tensor(clusters.groups[chosen]))

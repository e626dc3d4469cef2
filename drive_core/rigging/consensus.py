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
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree


def density_clusters(positions: np.ndarray, distance: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """positions (N, 3) -> (centres (C, 3), member indices per cluster): densest seeds first,
    each cluster's centre moved once to the mean of the unused points within `distance`."""
    if len(positions) == 0:
        return np.zeros((0, 3)), []
    tree = cKDTree(positions)
    neighbours = tree.query_ball_point(positions, distance)
    density = np.array([len(n) for n in neighbours])
    unused = np.ones(len(positions), dtype=bool)
    centres, members = [], []
    for seed in np.argsort(-density, kind="stable"):
        if not unused[seed]:
            continue
        near = np.array(neighbours[seed])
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


def consensus_joints(positions: torch.Tensor, groups: torch.Tensor, exists: torch.Tensor, points: torch.Tensor,
                     distance: float, surface_gap: float, group_count: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One character's R samples -> (joint positions (K, 3), group indices (K,)).

    positions (R, S, 3) canonical, groups (R, S) int, exists (R, S) bool per slot; points (P, 3)
    canonical, the sampled surface. A joint's group is its cluster's most common slot group."""
    r = positions.shape[0]
    on = exists.numpy()
    pos = positions.numpy()[on].astype(np.float64)
    sample = np.broadcast_to(np.arange(r)[:, None], on.shape)[on]
    grp = groups.numpy()[on]
    centres, members = density_clusters(pos, distance)
    if len(centres):
        on_surface = cKDTree(points.numpy()).query(centres)[0] < surface_gap
        keep = np.nonzero(on_surface)[0]
    else:
        keep = np.zeros(0, dtype=np.int64)
    samples_in = [np.unique(sample[members[c]]) for c in keep]
    p = np.array([len(s) / r for s in samples_in])
    with_joints = np.unique(np.concatenate(samples_in)) if samples_in else np.zeros(0)
    chosen = keep[expected_iou_choice(p, 1.0 - len(with_joints) / r)]
    out_groups = [np.bincount(grp[members[c]], minlength=group_count).argmax() for c in chosen]
    return (torch.as_tensor(centres[chosen].reshape(-1, 3), dtype=positions.dtype),
            torch.as_tensor(np.array(out_groups, dtype=np.int64)))

"""From GSDiff's cached secondary samples to a named skeleton, at any density, without the model.

`Rigger.rig` keeps what it sampled as `SecondarySamples` (plain arrays: the slots, their
consensus clusters with probabilities, the body joints, the sampled surface and its BoneFlow):
`decode(samples, density)` picks the clusters kept at that density (drive_core.rigging.consensus),
moves them onto their part (drive_core.rigging.parts), connects them to the body by BoneFlow + MST
and names them: 0.04 s for a 100k-splat character (0.006 s without the part step).

Kept joints (`drive rig --keep`, joints edited in the studio) are part of the samples: they are
given to the sampler (inpainting), their clusters never become new joints, and in the decoded
skeleton they keep their names, parents and exact positions; only the new joints are connected
and named by the usual rules.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.rigging.bones import connect, reindex_parents, topological_order
from drive_core.rigging.consensus import Clusters, DEFAULT_DENSITY, density_choice, ordered_choice
from drive_core.rigging.gsdiff import SECONDARY_GROUPS
from drive_core.rigging.naming import secondary_names
from drive_core.rigging.parts import snap_to_parts
from drive_core.rigging.predictors import CONSENSUS_MERGE
from drive_core.skeleton import BODY_JOINTS, GROUPS, Skeleton

#: A density: one number in [0, 1] for every group, {group name: number or None}, or None.
Density = float | None | dict


@dataclass(frozen=True)
class SecondarySamples:
    """What re-decoding needs, canonical frame (height 1) unless said.

    slots: (R, S, 4) float32 the R samples' slot values (x, y, z, e), normalised, as sampled
    (kept joints' slots included); slot_groups: (R, S) int64 into SECONDARY_GROUPS.
    clusters: the consensus candidates of the free slots (those of kept joints excluded).
    body: (25, 3) float32 body joints in BODY_JOINTS order. points: (P, 3) float32 the sampled
    surface; flow: (P, 3) float32 BoneFlow there. to_output: (4, 4) float64 canonical -> the
    rig's frame. kept: the kept joints in the rig's frame (all 25 body joints first, then kept
    secondary ones), or None when every joint was predicted. part_points: (Q, 3) float32
    canonical points, part_labels: (Q,) int64 their parts (GROUPS) by the part classifier and
    part_interior: (Q,) bool those inside their part, onto which new secondary joints are moved
    (drive_core.rigging.parts.snap_to_parts); None without a part classifier."""

    slots: np.ndarray
    slot_groups: np.ndarray
    clusters: Clusters
    body: np.ndarray
    points: np.ndarray
    flow: np.ndarray
    to_output: np.ndarray
    kept: Skeleton | None = None
    part_points: np.ndarray | None = None
    part_labels: np.ndarray | None = None
    part_interior: np.ndarray | None = None

    def in_frame(self, matrix: np.ndarray) -> "SecondarySamples":
        """The same samples decoding into another frame: `matrix` (4, 4) maps the rig's frame to it."""
        kept = None if self.kept is None else self.kept.transformed(matrix)
        return replace(self, to_output=np.asarray(matrix, np.float64) @ self.to_output, kept=kept)

    def with_kept(self, kept: Skeleton, new_groups: tuple[str, ...] = SECONDARY_GROUPS) -> "SecondarySamples":
        """These samples with `kept` (rig's frame; all body joints by name, any secondary joints)
        kept as they are: their clusters (within a cluster radius) no longer become new joints,
        nor do clusters outside `new_groups` (names of SECONDARY_GROUPS)."""
        kept = ordered_kept(kept)
        canonical = kept.transformed(np.linalg.inv(self.to_output)).positions
        secondary = canonical[len(BODY_JOINTS):]
        free = np.ones(len(self.clusters), dtype=bool)
        if len(secondary) and len(self.clusters):
            d = np.linalg.norm(self.clusters.centres[:, None] - secondary[None], axis=-1)
            free = d.min(axis=1) >= CONSENSUS_MERGE
        free &= np.isin(self.clusters.groups, [SECONDARY_GROUPS.index(g) for g in new_groups])
        return replace(self, clusters=self.clusters.subset(free), body=canonical[:len(BODY_JOINTS)], kept=kept)


def ordered_kept(kept: Skeleton) -> Skeleton:
    """`kept` with its 25 body joints first in BODY_JOINTS order (its secondary joints after, in
    their order); a DriveValueError names a missing body joint."""
    missing = [n for n in BODY_JOINTS if n not in kept.names]
    if missing:
        raise DriveValueError(f"the kept joints lack body joint {missing[0]}")
    body = [kept.index(n) for n in BODY_JOINTS]
    rest = [i for i in range(len(kept)) if kept.groups[i] != "body" and kept.names[i] not in BODY_JOINTS]
    order = body + rest
    parent_names = [None if kept.parents[i] < 0 else kept.names[kept.parents[i]] for i in order]
    return Skeleton.from_parent_names([kept.names[i] for i in order], parent_names, kept.positions[order],
                                      [kept.groups[i] for i in order])


def decode(samples: SecondarySamples, density: Density = None) -> Skeleton:
    """The skeleton (rig's frame) with the secondary joints kept at `density`: a number in
    [0, 1] for every group, {group: number or None}, or None (the expected-IoU choice, 0.5);
    see drive_core.rigging.consensus. The joint count never falls as density rises."""
    c = samples.clusters
    chosen = ordered_choice(c, density_choice(c, density, SECONDARY_GROUPS))
    centres, groups = c.centres[chosen].astype(np.float32), c.groups[chosen]
    if samples.part_labels is not None:
        kept = None if samples.kept is None else samples.kept.transformed(np.linalg.inv(samples.to_output)).positions
        centres = snap_to_parts(centres, groups + 1, samples.part_points, samples.part_labels, samples.part_interior,
                                kept)
    if samples.kept is None:
        return named_skeleton(samples.body, centres, groups, samples.points, samples.flow).transformed(
            samples.to_output)
    return _with_kept(samples, centres, groups)


def named_skeleton(body: np.ndarray, secondary: np.ndarray, secondary_groups: np.ndarray, points: np.ndarray,
                   flow: np.ndarray) -> Skeleton:
    """Canonical body joints (25, 3) and secondary joints (K, 3) with group indices (K,) into
    SECONDARY_GROUPS, the sampled points (P, 3) and their BoneFlow (P, 3) -> the named skeleton,
    bones by BoneFlow + MST, in topological order."""
    joints = np.concatenate([body, secondary.reshape(-1, 3)]).astype(np.float32)
    groups = np.concatenate([np.zeros(len(body), dtype=np.int64), np.asarray(secondary_groups, np.int64) + 1])
    parents = connect(joints, groups, points, flow)
    names = list(BODY_JOINTS) + secondary_names(parents, groups, joints)
    order = topological_order(parents)
    parents = reindex_parents(parents, order)
    joints, groups, names = joints[order], groups[order], [names[i] for i in order]
    return Skeleton(tuple(names), parents.astype(np.int32), joints, tuple(GROUPS[i] for i in groups))


def _with_kept(samples: SecondarySamples, new: np.ndarray, new_groups: np.ndarray) -> Skeleton:
    """Kept joints as they are (names, parents, positions), new joints (K, 3) canonical attached
    by BoneFlow + MST and named by the usual rules (a name a kept joint has gets the next free
    number)."""
    kept = samples.kept
    to_canonical = np.linalg.inv(samples.to_output)
    kept_c = kept.transformed(to_canonical).positions
    kept_groups = np.array([GROUPS.index(g) for g in kept.groups], dtype=np.int64)
    kept_groups[:len(BODY_JOINTS)] = 0
    joints = np.concatenate([kept_c, new.reshape(-1, 3)]).astype(np.float32)
    groups = np.concatenate([kept_groups, np.asarray(new_groups, np.int64) + 1])
    parents = connect(joints, groups, samples.points, samples.flow)
    parents[:len(kept)] = kept.parents  # the kept tree stays; new joints hang from it or each other
    generated = secondary_names(parents, groups, joints)[len(kept) - len(BODY_JOINTS):]
    taken = set(kept.names)
    names = list(kept.names) + [_free_name(n, taken) for n in generated]
    out = Skeleton.from_parent_names(names, [None if p < 0 else names[p] for p in parents], joints,
                                     [GROUPS[g] for g in groups]).transformed(samples.to_output)
    positions = out.positions.copy()
    positions[[out.index(n) for n in kept.names]] = kept.positions
    return Skeleton(out.names, out.parents, positions, out.groups)


def _free_name(name: str, taken: set) -> str:
    """`name`, or with its trailing number raised until no joint has it; added to `taken`."""
    stem, digits = name.rstrip("0123456789"), name[len(name.rstrip("0123456789")):]
    number = int(digits) if digits else 1
    while name in taken:
        number += 1
        name = f"{stem}{number:0{len(digits)}d}"
    taken.add(name)
    return name


def redecode(current: Skeleton, previous: Skeleton, samples: SecondarySamples, density: Density) -> Skeleton:
    """The studio's density slider: `samples` decoded at `density`, keeping the joints of
    `current` (the rig as edited) that differ from `previous` (the skeleton last decoded from the
    samples) in name, position, group or parent, and every body joint of `current`. All three
    in the samples' frame."""
    def joint(sk: Skeleton, i: int) -> tuple:
        p = sk.parents[i]
        return sk.names[i], sk.positions[i].tobytes(), sk.groups[i], None if p < 0 else sk.names[p]

    before = {joint(previous, i) for i in range(len(previous))}
    edited = np.array([joint(current, i) not in before for i in range(len(current))], dtype=bool)
    if not edited.any():
        return decode(samples, density)
    kept, _ = current.subset(edited | np.array([g == "body" for g in current.groups], dtype=bool))
    return decode(samples.with_kept(kept), density)

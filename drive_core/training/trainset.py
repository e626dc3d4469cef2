"""A dataset directory packed into the arrays the training stages read (one `.npz` next to the
manifest, rebuilt when the manifest changes).

Every sample becomes fixed-size rows: its first POINTS farthest-point-sampled means (a prefix of
the stored sample, hence itself a farthest-point sample), their colours and view coordinates,
the four views downsampled to VIEW_SIZE, and the skeleton padded to MAX_JOINTS joints.

| key | shape | meaning |
|---|---|---|
| points | (S, P, 3) float32 | canonical means |
| colors | (S, P, 3) uint8 | base colours |
| views | (S, 4, VIEW_SIZE, VIEW_SIZE, 3) uint8 | front, back, left, right |
| uv | (S, 4, P, 2) float16 | the points in each view, [-1, 1] |
| joints | (S, MAX_JOINTS, 3) float32 | body joints in BODY_JOINTS order, the secondary joints, other body joints |
| joint_count | (S,) int16 | joints used in each row (25 + secondary + other body joints) |
| body_present | (S, 25) bool | which body joints the source had (VRM files lack UpperChest) |
| parents | (S, MAX_JOINTS) int16 | parent index in the row's own order, -1 for the root and padding |
| groups | (S, MAX_JOINTS) uint8 | index into drive_core.skeleton.GROUPS |
| skin_index, skin_weight | (S, P, 4) int16, float16 | the points' top-4 weights over the row's joints |
| split | (S,) uint8 | 0 train, 1 val, 2 test |
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drive_core.data.sample import read_sample
from drive_core.errors import DriveFormatError
from drive_core.atomic import atomic_output
from drive_core.progress import Progress
from drive_core.rigging.inputs import POINTS, RigInputs
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, GROUPS, Skeleton

MAX_JOINTS = 160
#: Bumped when rows are packed differently, so older packed copies are rebuilt (2: other body
#: joints after the secondary ones).
PACKING = "v2"
SPLITS = ("train", "val", "test")
KEYS = ("points", "colors", "views", "uv", "joints", "joint_count", "body_present", "parents", "groups",
        "skin_index", "skin_weight", "split")


def canonical_order(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """Order a skeleton as the rigger does: BODY_JOINTS first (missing ones marked), then the
    secondary (hair, cloth, accessory) joints, then any other joint of group body (the fingers,
    twist and face bones of real rigs, which only the skinning and bone stages see).

    Returns (order (25 + secondary,) int64 into the skeleton with -1 for a missing body joint,
    body_present (25,) bool)."""
    index = {n: i for i, n in enumerate(skeleton.names)}
    body = np.array([index.get(n, -1) for n in BODY_JOINTS], dtype=np.int64)
    others = [i for i, n in enumerate(skeleton.names) if n not in set(BODY_JOINTS)]
    rest = np.array([i for i in others if skeleton.groups[i] != "body"]
                    + [i for i in others if skeleton.groups[i] == "body"], dtype=np.int64)
    return np.concatenate([body, rest]), body >= 0


def _fill_missing_body(positions: np.ndarray, present: np.ndarray) -> np.ndarray:
    """A missing body joint sits halfway between its parent and its first present child."""
    out = positions.copy()
    for j in np.flatnonzero(~present):
        parent = BODY_PARENTS[j]
        children = [c for c, p in enumerate(BODY_PARENTS) if p == j and present[c]]
        out[j] = 0.5 * (out[parent] + out[children[0]]) if children else out[parent]
    return out


def pack_sample(sample) -> dict[str, np.ndarray]:
    """One DatasetSample -> one row of every KEYS array (without split)."""
    g = sample.gaussians
    inputs = RigInputs.from_gaussians(g, sample.views, sample.fps_index)
    order, present = canonical_order(sample.skeleton)
    if len(order) > MAX_JOINTS:
        order = order[:MAX_JOINTS]
    old_to_new = np.full(len(sample.skeleton) + 1, -1, dtype=np.int64)
    old_to_new[order[order >= 0]] = np.flatnonzero(order >= 0)
    joints = np.zeros((MAX_JOINTS, 3), dtype=np.float32)
    parents = np.full(MAX_JOINTS, -1, dtype=np.int16)
    groups = np.zeros(MAX_JOINTS, dtype=np.uint8)
    n = len(order)
    pos = np.where(order[:, None] >= 0, sample.skeleton.positions[np.maximum(order, 0)], 0.0)
    pos[:25] = _fill_missing_body(pos[:25], present)
    joints[:n] = pos
    parents[:25] = BODY_PARENTS
    for k in range(25, n):
        p = old_to_new[sample.skeleton.parents[order[k]]]
        parents[k] = p if p >= 0 else 5  # a secondary joint whose parent was dropped hangs from the head
        groups[k] = GROUPS.index(sample.skeleton.groups[order[k]])
    idx = sample.fps_index[:POINTS]
    skin_j = old_to_new[sample.skin.joint_index[idx]]
    skin_w = np.where(skin_j >= 0, sample.skin.joint_weight[idx], 0.0)
    # a weight on a dropped joint goes to the row's heaviest kept joint
    skin_j = np.maximum(skin_j, 0)
    skin_w /= np.maximum(skin_w.sum(axis=1, keepdims=True), 1e-8)
    return {
        "points": inputs.points, "colors": np.rint(inputs.colors * 255).astype(np.uint8), "views": inputs.views,
        "uv": inputs.uv.astype(np.float16), "joints": joints, "joint_count": np.int16(n), "body_present": present,
        "parents": parents, "groups": groups, "skin_index": skin_j.astype(np.int16),
        "skin_weight": skin_w.astype(np.float16),
    }


@dataclass(frozen=True)
class TrainSet:
    """The packed arrays (see the module docstring) of one dataset directory."""

    arrays: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.arrays["split"])

    def indices(self, split: str) -> np.ndarray:
        return np.flatnonzero(self.arrays["split"] == SPLITS.index(split))


def _manifest_digest(manifest: Path) -> str:
    return hashlib.sha256(manifest.read_bytes()).hexdigest()[:16]


def load_trainset(data_dir: str | Path, progress: bool = True) -> TrainSet:
    """Pack (or reuse the packed copy of) the dataset in data_dir."""
    data_dir = Path(data_dir)
    manifest_path = data_dir / "manifest.json"
    try:
        manifest = json.loads(manifest_path.read_text())
        entries = manifest["samples"]
    except FileNotFoundError:
        raise DriveFormatError(manifest_path, "no dataset manifest here; build one with `drive dataset build`") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise DriveFormatError(manifest_path, f"not a dataset manifest: {exc}") from None
    cache = data_dir / f"trainset-{_manifest_digest(manifest_path)}-p{POINTS}-{PACKING}.npz"
    if cache.exists():
        with np.load(cache, allow_pickle=False) as data:
            return TrainSet({k: data[k] for k in KEYS})
    rows = []
    with Progress(len(entries), "packing samples", enabled=progress) as bar:
        for entry in entries:
            row = pack_sample(read_sample(data_dir / entry["file"]))
            row["split"] = np.uint8(SPLITS.index(entry["split"]))
            rows.append(row)
            bar.advance()
    arrays = {k: np.stack([r[k] for r in rows]) for k in KEYS}
    with atomic_output(cache, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)
    return TrainSet(arrays)


def parse_mix(spec: str) -> list[tuple[str, int]]:
    """`drive train --data` -> [(dataset dir, repeats)]: comma-separated folders, each optionally
    `DIR*K` to show its training rows K times an epoch (e.g. "data/real_humanoid*4,data/posed1200")."""
    parts = []
    for item in (x.strip() for x in spec.split(",")):
        if not item:
            continue
        folder, star, count = item.rpartition("*") if "*" in item else (item, "", "1")
        if not count.isdigit() or int(count) < 1:
            raise DriveFormatError(spec, f"{item!r}: a repeat count must be a whole number >= 1 (DIR*K)")
        parts.append((folder, int(count)))
    if not parts:
        raise DriveFormatError(spec, "no dataset folder given")
    return parts


def load_training_mix(spec: str, progress: bool = True) -> tuple[TrainSet, np.ndarray]:
    """The datasets of `spec` (parse_mix) stacked in order -> (TrainSet of all their rows, training
    row indices with each dataset's train rows repeated as asked). Validation and test rows
    appear once, first dataset first."""
    sets, train_rows, offset = [], [], 0
    for folder, repeats in parse_mix(spec):
        ts = load_trainset(folder, progress)
        sets.append(ts)
        train_rows.append(np.tile(ts.indices("train") + offset, repeats))
        offset += len(ts)
    if len(sets) == 1:
        return sets[0], train_rows[0]
    arrays = {k: np.concatenate([t.arrays[k] for t in sets]) for k in KEYS}
    return TrainSet(arrays), np.concatenate(train_rows)

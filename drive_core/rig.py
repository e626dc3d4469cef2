"""Rig = Skeleton + sparse top-4 skin weights, and the rig file format (docs/rig_format.md).

`NAME.rig.json` holds the joints and, optionally, "springs": per-chain spring-bone settings
{first joint name: {"stiffness", "drag", "gravity_power", "gravity_dir": [x, y, z], "hit_radius"}}
(drive_core.animation.springs.SpringParams; chains without an entry use their group's defaults).
`NAME.rig.npz` (named by the JSON's "skin") holds points (N, 3) float32, joint_index (N, 4)
int32 and joint_weight (N, 4) float32; the JSON's "skin_sha256" is that file's digest, so a
JSON and an npz from two different saves (a save killed between its two renames) never pass as
one rig. Every reader of rig files goes through `rig_from_document`, which also enforces the
limits every command relies on (`check_skeleton`).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.atomic import write_atomic, write_atomic_files
from drive_core.files import read_file_bytes, read_referenced_file
from drive_core.npz import content_digest, read_npz
from drive_core.skeleton import GROUPS, Skeleton
from drive_core.spring_params import SpringParams

FORMAT = "drive-rig"
VERSION = 1
WEIGHT_SUM_TOLERANCE = 1e-3
#: Most joints a rig file may hold (joint indices of glTF skins are 16-bit at most).
MAX_JOINTS = 65535
#: Smallest extent of a rig's joints along its largest axis, in its units: below it the joints
#: sit at one point and no pose, retargeting or skinning means anything.
MIN_EXTENT = 1e-4


@dataclass(frozen=True)
class SkinWeights:
    """points: (N, 3) float32 skinned elements (Gaussian means or mesh vertices, in file order).
    joint_index: (N, 4) int32 joints per point; joint_weight: (N, 4) float32, rows sum to 1,
    unused slots weight 0."""

    points: np.ndarray
    joint_index: np.ndarray
    joint_weight: np.ndarray

    def __post_init__(self):
        points = np.asarray(self.points, dtype=np.float32)
        index = np.asarray(self.joint_index)
        weight = np.asarray(self.joint_weight, dtype=np.float32)
        n = points.shape[0] if points.ndim == 2 else -1
        if points.shape != (n, 3) or index.shape != (n, 4) or weight.shape != (n, 4):
            raise DriveValueError(
                f"skin arrays must be points (N, 3), joint_index (N, 4), joint_weight (N, 4); got "
                f"{points.shape}, {index.shape}, {weight.shape}")
        if n and not np.issubdtype(index.dtype, np.integer):
            raise DriveValueError("skin joint_index must be integers")
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(weight))):
            raise DriveValueError("skin points or weights contain NaN or infinity")
        if n and (weight.min() < 0 or index.min() < 0):
            raise DriveValueError("skin weights and joint indices must be non-negative")
        sums = weight.sum(axis=1)
        bad = np.flatnonzero(np.abs(sums - 1.0) > WEIGHT_SUM_TOLERANCE)
        if len(bad):
            raise DriveValueError(f"skin weights of point {bad[0]} sum to {sums[bad[0]]:.4f}, not 1 ({len(bad)} such rows)")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "joint_index", index.astype(np.int32))
        object.__setattr__(self, "joint_weight", weight)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @staticmethod
    def from_dense(points: np.ndarray, weights: np.ndarray) -> "SkinWeights":
        """Keep the 4 largest of each row of dense weights (N, J) and renormalise."""
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 2 or w.shape[0] != len(points):
            raise DriveValueError(f"dense weights must be (N, J) with N = {len(points)}, got {w.shape}")
        k = min(4, w.shape[1])
        top = np.argsort(-w, axis=1, kind="stable")[:, :k]
        vals = np.take_along_axis(w, top, axis=1)
        sums = vals.sum(axis=1, keepdims=True)
        if np.any(sums <= 0):
            raise DriveValueError("some points have no positive weight")
        index = np.zeros((len(w), 4), dtype=np.int32)
        weight = np.zeros((len(w), 4), dtype=np.float32)
        index[:, :k], weight[:, :k] = top, vals / sums
        return SkinWeights(points, index, weight)

    def dense(self, joints: int) -> np.ndarray:
        """(N, joints) float32 dense weight matrix."""
        out = np.zeros((len(self), joints), dtype=np.float32)
        np.add.at(out, (np.repeat(np.arange(len(self)), 4), self.joint_index.ravel()), self.joint_weight.ravel())
        return out


@dataclass(frozen=True)
class Rig:
    """A skeleton with optional skinning. source: the file the rig belongs to (informational).
    springs: {chain's first joint name: SpringParams} overriding the group defaults."""

    skeleton: Skeleton
    skin: SkinWeights | None = None
    source: str = ""
    springs: dict = field(default_factory=dict)

    def __post_init__(self):
        unknown = sorted(set(self.springs) - set(self.skeleton.names))
        if unknown:
            raise DriveValueError(f"spring settings for joints the skeleton lacks: {', '.join(unknown[:5])}")
        if self.skin is not None and len(self.skin) and self.skin.joint_index.max() >= len(self.skeleton):
            raise DriveValueError(
                f"skin refers to joint {self.skin.joint_index.max()} but the skeleton has {len(self.skeleton)} joints")


def _skin_path(json_path: Path) -> Path:
    name = json_path.name
    stem = name[: -len(".rig.json")] if name.endswith(".rig.json") else json_path.stem
    return json_path.with_name(f"{stem}.rig.npz")


def rig_document(rig: Rig, skin_name: str | None, skin_digest: str | None = None) -> dict:
    """The rig file's JSON object for `rig`; skin_name: the skin .npz beside it (None: no skin),
    skin_digest: that file's `content_digest`."""
    sk = rig.skeleton
    doc = {
        "format": FORMAT, "version": VERSION, "source": rig.source, "units": "m", "up": "+Y",
        "joints": [
            {"name": n, "parent": int(p), "position": [round(float(v), 6) for v in pos], "group": g}
            for n, p, pos, g in zip(sk.names, sk.parents, sk.positions, sk.groups)
        ],
    }
    if rig.springs:
        doc["springs"] = {name: {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(p).items()}
                          for name, p in rig.springs.items()}
    if skin_name is not None:
        doc["skin"] = skin_name
        if skin_digest is not None:
            doc["skin_sha256"] = skin_digest
    return doc


def skin_file_bytes(skin: SkinWeights, compress: bool = True) -> bytes:
    """The skin arrays as the bytes of an .npz file (compress=False is faster, larger)."""
    buffer = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buffer, points=skin.points, joint_index=skin.joint_index,
                                                    joint_weight=skin.joint_weight)
    return buffer.getvalue()


def write_rig(path: str | os.PathLike, rig: Rig) -> None:
    """Write `path` (NAME.rig.json) and, with skinning, NAME.rig.npz beside it, as one unit:
    both are written and fsynced under temporary names, then the npz and the JSON renamed."""
    path = Path(path)
    if rig.skin is None:
        write_atomic(path, [json.dumps(rig_document(rig, None), indent=1).encode("utf-8")])
        return
    skin_path, skin = _skin_path(path), skin_file_bytes(rig.skin)
    doc = rig_document(rig, skin_path.name, content_digest(skin))
    write_atomic_files([(skin_path, skin), (path, json.dumps(doc, indent=1).encode("utf-8"))])


def read_rig(path: str | os.PathLike) -> Rig:
    """Read a rig file; any problem raises DriveFormatError naming the file."""
    path = Path(path)
    try:
        doc = json.loads(read_file_bytes(path).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DriveFormatError(path, f"not valid JSON: {exc}") from None
    except RecursionError:
        raise DriveFormatError(path, "not a rig file: its JSON is nested too deeply") from None
    return rig_from_document(doc, path)


def check_skeleton(path: str | os.PathLike, skeleton: Skeleton) -> None:
    """The limits every command relies on: at least one joint and at most MAX_JOINTS, exactly
    one root, joints spread over at least MIN_EXTENT. Raises DriveFormatError naming `path`."""
    if len(skeleton) == 0:
        raise DriveFormatError(path, "the rig has no joints")
    if len(skeleton) > MAX_JOINTS:
        raise DriveFormatError(path, f"the rig has {len(skeleton)} joints; at most {MAX_JOINTS} are supported")
    roots = np.flatnonzero(np.asarray(skeleton.parents) < 0)
    if len(roots) != 1:
        names = ", ".join(skeleton.names[r] for r in roots[:3])
        raise DriveFormatError(path, f"the rig has {len(roots)} root joints ({names}); it needs exactly one")
    extent = float(np.ptp(skeleton.positions, axis=0).max())
    if not extent >= MIN_EXTENT:
        raise DriveFormatError(path, f"the rig's joints all lie within {extent:.2g} of one point: "
                                     "it has no size to pose or skin")


def rig_from_document(doc, path: str | os.PathLike) -> Rig:
    """The Rig of a rig file's JSON object `doc` read from `path` (its skin .npz lies beside
    `path`); any problem raises DriveFormatError naming the file."""
    path = Path(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DriveFormatError(path, f'not a rig file (expected "format": "{FORMAT}")')
    if doc.get("version") != VERSION:
        raise DriveFormatError(path, f"unsupported rig version {doc.get('version')!r} (this reader knows {VERSION})")
    joints = doc.get("joints")
    if not isinstance(joints, list):
        raise DriveFormatError(path, '"joints" must be a list')
    if len(joints) > MAX_JOINTS:
        raise DriveFormatError(path, f"the rig has {len(joints)} joints; at most {MAX_JOINTS} are supported")
    names, parents, positions, groups = [], [], [], []
    for i, j in enumerate(joints):
        if not isinstance(j, dict):
            raise DriveFormatError(path, f"joint {i} is not an object")
        name, parent, pos, group = j.get("name"), j.get("parent"), j.get("position"), j.get("group", "body")
        if not isinstance(name, str) or not name:
            raise DriveFormatError(path, f"joint {i} has no name")
        if not isinstance(parent, int) or isinstance(parent, bool):
            raise DriveFormatError(path, f"joint {i} ({name}): parent must be an integer index")
        if (not isinstance(pos, list) or len(pos) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)):
            raise DriveFormatError(path, f"joint {i} ({name}): position must be three numbers")
        if group not in GROUPS:
            raise DriveFormatError(path, f"joint {i} ({name}): group {group!r} is not one of {', '.join(GROUPS)}")
        if parent >= len(joints):
            raise DriveFormatError(path, f"joint {i} ({name}): parent {parent} is out of range")
        names.append(name), parents.append(parent), positions.append(pos), groups.append(group)
    _check_hierarchy(path, names, parents)
    try:
        skeleton = Skeleton(tuple(names), np.array(parents, dtype=np.int32),
                            np.array(positions, dtype=np.float64).reshape(-1, 3), tuple(groups))
    except DriveValueError as exc:
        raise DriveFormatError(path, str(exc)) from None
    check_skeleton(path, skeleton)
    skin = None
    if doc.get("skin") is not None:
        skin = _read_skin(path, doc["skin"], doc.get("skin_sha256"))
    springs = _read_springs(path, doc.get("springs", {}))
    try:
        return Rig(skeleton, skin, str(doc.get("source", "")), springs)
    except DriveValueError as exc:
        raise DriveFormatError(path, str(exc)) from None


def _read_springs(path: Path, entries) -> dict:
    if not isinstance(entries, dict):
        raise DriveFormatError(path, '"springs" must be an object of joint name -> settings')
    keys = {"stiffness", "drag", "gravity_power", "gravity_dir", "hit_radius"}
    out = {}
    for name, values in entries.items():
        if not isinstance(values, dict) or set(values) != keys:
            raise DriveFormatError(path, f"springs of {name}: give exactly {', '.join(sorted(keys))}")
        d = values["gravity_dir"]
        numbers = [values[k] for k in keys - {"gravity_dir"}] + (list(d) if isinstance(d, list) else [None])
        if not isinstance(d, list) or len(d) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in numbers):
            raise DriveFormatError(path, f"springs of {name}: values must be numbers, gravity_dir three of them")
        try:
            out[name] = SpringParams(**{**values, "gravity_dir": tuple(d)})
        except DriveValueError as exc:
            raise DriveFormatError(path, f"springs of {name}: {exc}") from None
    return out


def _check_hierarchy(path: Path, names: list[str], parents: list[int]) -> None:
    """Name the exact problem: a cycle, or a parent listed after its child."""
    for i, p in enumerate(parents):
        if p < -1:
            raise DriveFormatError(path, f"joint {i} ({names[i]}): parent {p} is invalid")
        if p >= i:
            seen, j = set(), i
            while j >= 0 and j not in seen:
                seen.add(j)
                j = parents[j]
            if j >= 0:
                raise DriveFormatError(path, f"joint hierarchy has a cycle through joint {j} ({names[j]})")
            raise DriveFormatError(path, f"joint {i} ({names[i]}) comes before its parent {p} ({names[p]})")


def _read_skin(path: Path, name, digest) -> SkinWeights:
    """The skin file `name` beside the rig file `path`; digest: its recorded SHA-256 (None in
    files written before digests were recorded), which the file must match."""
    if not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name:
        raise DriveFormatError(path, '"skin" must be a file name beside the rig file')
    if digest is not None and not isinstance(digest, str):
        raise DriveFormatError(path, '"skin_sha256" must be a hex string')
    skin_path = path.with_name(name)
    try:
        missing = not skin_path.exists() and not skin_path.is_symlink()
    except OSError:
        raise DriveFormatError(path, '"skin" is not a usable file name') from None
    if missing:
        raise DriveFormatError(path, f"the skin file it names, {name}, is missing")
    data = read_referenced_file(path, name, "skin")
    if digest is not None and content_digest(data) != digest.lower():
        raise DriveFormatError(skin_path, f"does not belong to {path.name}: it was written by another save "
                                          "(an interrupted save, or a file copied over it)")
    arrays = read_npz(skin_path, ("points", "joint_index", "joint_weight"), data)
    try:
        return SkinWeights(**arrays)
    except DriveValueError as exc:
        raise DriveFormatError(skin_path, str(exc)) from None

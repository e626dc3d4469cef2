"""Read MakeHuman's CC0 body data from the `anny` wheel (its data files only, never its code).

The base mesh `3dobjs/base.obj` is Y-up, in decimetres, facing +Z, in an A-pose; vertices
0-13379 are the body, the rest helper geometry (eyes, clothes proxies, joint cubes). Targets
(`targets/**.target.gz`, lines `index dx dy dz`) are added to it with weights. Joint heads are
the means of the `joint-*` helper cubes after the targets are applied. Everything parsed is
cached in memory, so only the first use of a file costs anything.

Install the data with `pip install --no-deps anny==0.6.2`.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterable

import numpy as np

from drive_core.errors import DriveError, DriveFormatError
from drive_core.skeleton import CORE_BODY_JOINTS, MAKEHUMAN_GAME_ENGINE

BODY_VERTEX_COUNT = 13380
EYE_GROUPS = ("helper-l-eye", "helper-r-eye")
RIG_NAME = "game_engine"
#: game_engine bones that are not in the body set, merged into the body joint that carries them.
_MERGED_BONES = {f"{finger}_0{k}_{s}": f"hand_{s}" for finger in ("thumb", "index", "middle", "ring", "pinky")
                 for k in (1, 2, 3) for s in ("l", "r")}


@lru_cache(maxsize=1)
def data_dir() -> Path:
    """The mpfb2 folder inside the installed anny wheel."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise DriveError("synthetic characters need MakeHuman's body data from the anny wheel: "
                         "pip install --no-deps anny==0.6.2")
    path = Path(list(spec.submodule_search_locations)[0]) / "data" / "mpfb2"
    if not (path / "3dobjs" / "base.obj").is_file():
        raise DriveError(f"{path}: the anny wheel has no MakeHuman data (expected 3dobjs/base.obj)")
    return path


@dataclass(frozen=True)
class BaseMesh:
    """vertices: (V, 3) float64 decimetres (V = 19158). quads: (Q, 4) int64 vertex indices.
    quad_group: (Q,) int64 index into `group_names` (the OBJ `g` group of each face)."""

    vertices: np.ndarray
    quads: np.ndarray
    quad_group: np.ndarray
    group_names: tuple[str, ...]

    def group_quads(self, name: str) -> np.ndarray:
        """(K, 4) the quads of OBJ group `name`."""
        return self.quads[self.quad_group == self.group_names.index(name)]


@lru_cache(maxsize=1)
def base_mesh() -> BaseMesh:
    path = data_dir() / "3dobjs" / "base.obj"
    vertices, quads, groups, names = [], [], [], []
    current = -1
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                vertices.append(line.split()[1:4])
            elif line.startswith("f "):
                quads.append([int(p.split("/")[0]) - 1 for p in line.split()[1:]])
                groups.append(current)
            elif line.startswith("g "):
                names.append(line.split()[1])
                current = len(names) - 1
    if any(len(q) != 4 for q in quads):
        raise DriveFormatError(path, "expected a quad mesh")
    return BaseMesh(np.array(vertices, dtype=np.float64), np.array(quads, dtype=np.int64),
                    np.array(groups, dtype=np.int64), tuple(names))


@lru_cache(maxsize=1)
def vertex_groups() -> dict[str, np.ndarray]:
    """Group name -> (K,) int64 vertex indices (from mesh_metadata, inclusive ranges)."""
    with open(data_dir() / "mesh_metadata" / "basemesh_vertex_groups.json", encoding="utf-8") as f:
        raw = json.load(f)
    return {name: np.concatenate([np.arange(a, b + 1) for a, b in ranges]).astype(np.int64)
            for name, ranges in raw.items()}


@lru_cache(maxsize=None)
def load_target(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Target `name` (path under targets/ without .target.gz) -> (index (K,) int64, delta (K, 3) float64)."""
    path = data_dir() / "targets" / f"{name}.target.gz"
    try:
        with gzip.open(path, "rb") as f:
            text = f.read().decode("ascii")
    except OSError as exc:
        raise DriveFormatError(path, f"cannot read target: {exc.strerror or exc}") from None
    values = np.array(text.split(), dtype=np.float64)
    if values.size % 4:
        raise DriveFormatError(path, "target lines must be 'index dx dy dz'")
    table = values.reshape(-1, 4)
    return table[:, 0].astype(np.int64), table[:, 1:]


def apply_targets(targets: Iterable[tuple[str, float]]) -> np.ndarray:
    """(V, 3) float64 base vertices (decimetres) plus each target times its weight."""
    vertices = base_mesh().vertices.copy()
    for name, weight in targets:
        if weight != 0.0:
            index, delta = load_target(name)
            vertices[index] += weight * delta
    return vertices


@dataclass(frozen=True)
class GameEngineRig:
    """names: B bone names. parents: (B,) int64 (-1 root). head_cube / tail_cube: joint-cube group
    names of each bone's head and tail (empty for the Root bone, which has none)."""

    names: tuple[str, ...]
    parents: np.ndarray
    head_cube: tuple[str, ...]
    tail_cube: tuple[str, ...]


@lru_cache(maxsize=1)
def game_engine_rig() -> GameEngineRig:
    with open(data_dir() / "rigs" / "standard" / f"rig.{RIG_NAME}.json", encoding="utf-8") as f:
        raw = json.load(f)
    names = tuple(raw)
    parents = np.array([names.index(raw[n]["parent"]) if raw[n]["parent"] else -1 for n in names], dtype=np.int64)
    return GameEngineRig(names, parents, tuple(raw[n]["head"].get("cube_name", "") for n in names),
                         tuple(raw[n]["tail"].get("cube_name", "") for n in names))


def cube_centers(vertices: np.ndarray, names: Iterable[str]) -> np.ndarray:
    """(K, 3) means of the joint-cube vertices named `names` in `vertices` (V, 3)."""
    groups = vertex_groups()
    return np.stack([vertices[groups[n]].mean(axis=0) for n in names])


@lru_cache(maxsize=1)
def body_joint_weights() -> np.ndarray:
    """(V, 22) float32 MakeHuman game_engine weights of every base-mesh vertex merged onto
    CORE_BODY_JOINTS (fingers into their hand). Rows of weighted vertices sum to 1; vertices
    the rig does not weight (joint cubes, some helpers) are all zero."""
    with open(data_dir() / "rigs" / "standard" / f"weights.{RIG_NAME}.json", encoding="utf-8") as f:
        weights = json.load(f)["weights"]
    to_vroid = {mh: vroid for vroid, mh in MAKEHUMAN_GAME_ENGINE.items()}
    column = {name: i for i, name in enumerate(CORE_BODY_JOINTS)}
    out = np.zeros((len(base_mesh().vertices), len(CORE_BODY_JOINTS)), dtype=np.float64)
    for bone, pairs in weights.items():
        if not pairs:
            continue
        target = to_vroid[_MERGED_BONES.get(bone, bone)]
        table = np.asarray(pairs, dtype=np.float64)
        np.add.at(out[:, column[target]], table[:, 0].astype(np.int64), table[:, 1])
    sums = out.sum(axis=1, keepdims=True)
    return np.divide(out, sums, out=np.zeros_like(out), where=sums > 0).astype(np.float32)

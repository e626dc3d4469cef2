"""Secondary parts of a synthetic character: joint chains, the geometry each chain drives, and
the ground-truth weights that tie them together.

A `Part` is a coloured triangle mesh with per-vertex weights over a few joints, named by
either a body joint (BODY_JOINTS) or a joint of one of the part's own `Chain`s. Chains run root
to tip; the root's parent is a body joint or a joint of an earlier chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveValueError


@dataclass(frozen=True)
class Chain:
    """names: K joint names, root first. parent: name of the joint the root hangs from.
    positions: (K, 3) float32. group: a drive_core.skeleton.GROUPS entry."""

    names: tuple[str, ...]
    parent: str
    positions: np.ndarray
    group: str

    def __post_init__(self):
        object.__setattr__(self, "positions", np.asarray(self.positions, dtype=np.float32).reshape(-1, 3))
        if len(self.names) != len(self.positions) or not self.names:
            raise DriveValueError(f"chain has {len(self.names)} names for {len(self.positions)} positions")


@dataclass(frozen=True)
class Part:
    """kind: what it is ("hair_cap", "skirt", ...). vertices: (V, 3) float32. faces: (F, 3) int64.
    face_rgb: (F, 3) float32 in [0, 1]. joints: C joint names (body or chain joints) that the
    columns of weights (V, C) float32 refer to; rows sum to 1. chains: the joints it adds."""

    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    face_rgb: np.ndarray
    joints: tuple[str, ...]
    weights: np.ndarray
    chains: tuple[Chain, ...] = ()

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float32).reshape(-1, 3)
        f = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        rgb = np.broadcast_to(np.asarray(self.face_rgb, dtype=np.float32), (len(f), 3)).copy()
        w = np.asarray(self.weights, dtype=np.float32).reshape(len(v), len(self.joints))
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise DriveValueError(f"part {self.kind}: face indices outside its {len(v)} vertices")
        if not np.allclose(w.sum(axis=1), 1.0, atol=1e-4):
            raise DriveValueError(f"part {self.kind}: weight rows must sum to 1")
        for name, value in (("vertices", v), ("faces", f), ("face_rgb", rgb), ("weights", w)):
            object.__setattr__(self, name, value)

    @property
    def joint_count(self) -> int:
        return sum(len(c.names) for c in self.chains)


def rigid_part(kind: str, vertices: np.ndarray, faces: np.ndarray, rgb, joint: str) -> Part:
    """A part that follows one joint."""
    return Part(kind, vertices, faces, rgb, (joint,), np.ones((len(vertices), 1)))


def merge_parts(kind: str, parts: list[Part]) -> Part:
    """One part from several (their joints united, chains concatenated)."""
    joints: list[str] = []
    for p in parts:
        joints += [j for j in p.joints if j not in joints]
    column = {j: i for i, j in enumerate(joints)}
    weights = np.zeros((sum(len(p.vertices) for p in parts), len(joints)), dtype=np.float32)
    row = 0
    for p in parts:
        weights[row:row + len(p.vertices), [column[j] for j in p.joints]] = p.weights
        row += len(p.vertices)
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])[:-1]
    return Part(kind, np.concatenate([p.vertices for p in parts]),
                np.concatenate([p.faces + o for p, o in zip(parts, offsets)]),
                np.concatenate([p.face_rgb for p in parts]), tuple(joints), weights,
                tuple(c for p in parts for c in p.chains))


# ----------------------------------------------------------------------------- geometry
def grid_faces(rows: int, cols: int, wrap: bool = False) -> np.ndarray:
    """(F, 3) triangles of a rows x cols vertex grid (row-major); wrap closes the columns."""
    c = cols if wrap else cols - 1
    r, k = np.meshgrid(np.arange(rows - 1), np.arange(c), indexing="ij")
    a = r * cols + k
    b = r * cols + (k + 1) % cols
    a2, b2 = a + cols, b + cols
    return np.concatenate([np.stack([a, a2, b], -1).reshape(-1, 3), np.stack([b, a2, b2], -1).reshape(-1, 3)])


def polyline_frames(points: np.ndarray, outward: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangents, outward normals and binormals (each (M, 3)) along points (M, 3); outward (M, 3)
    is a rough outward direction, made perpendicular to the tangent."""
    t = np.gradient(points, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    n = outward - np.sum(outward * t, axis=1, keepdims=True) * t
    bad = np.linalg.norm(n, axis=1) < 1e-6
    n[bad] = np.cross(t[bad], [1.0, 0.0, 0.0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return t, n, np.cross(t, n)


def tube(points: np.ndarray, outward: np.ndarray, width: np.ndarray, thickness: np.ndarray,
         sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A tube with elliptic sections along points (M, 3): half-axes width (M,) across and
    thickness (M,) along `outward` (M, 3). Returns vertices (M * sides, 3), ring-major, and faces."""
    _, n, b = polyline_frames(points, outward)
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = (width[:, None, None] * np.cos(a)[None, :, None] * b[:, None, :]
            + thickness[:, None, None] * np.sin(a)[None, :, None] * n[:, None, :])
    vertices = (points[:, None, :] + ring).reshape(-1, 3)
    return vertices, grid_faces(len(points), sides, wrap=True)


def arc_length(points: np.ndarray) -> np.ndarray:
    """(M,) cumulative length along points (M, 3), 0 at the first."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def resample(points: np.ndarray, count: int) -> np.ndarray:
    """(count, 3) points evenly spaced by arc length along the polyline points (M, 3)."""
    s = arc_length(points)
    targets = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(targets, s, points[:, k]) for k in range(3)], axis=1)


def smooth_polyline(points: np.ndarray, passes: int = 2) -> np.ndarray:
    """Points (M, 3) with interior points averaged with their neighbours `passes` times."""
    p = points.copy()
    for _ in range(passes):
        p[1:-1] = 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]
    return p


# ----------------------------------------------------------------------------- weights
def along_weights(s: np.ndarray, joint_s: np.ndarray) -> np.ndarray:
    """(V, K) weights of points at arc parameter s (V,) over K chain joints at increasing
    parameters joint_s (K,): linear between consecutive joints, all on the first before it and
    on the last beyond it (the last joint drives the tip)."""
    s = np.asarray(s, dtype=np.float64)
    k = len(joint_s)
    out = np.zeros((len(s), k))
    if k == 1:
        out[:] = 1.0
        return out
    seg = np.clip(np.searchsorted(joint_s, s, side="right") - 1, 0, k - 2)
    t = np.clip((s - joint_s[seg]) / np.maximum(joint_s[seg + 1] - joint_s[seg], 1e-12), 0.0, 1.0)
    rows = np.arange(len(s))
    out[rows, seg] = 1.0 - t
    out[rows, seg + 1] += t
    return out


def around_weights(theta: np.ndarray, chain_theta: np.ndarray) -> np.ndarray:
    """(V, C) weights of points at azimuth theta (V,) over C chains at increasing azimuths
    chain_theta (C,) in [0, 2π): linear between the two neighbouring chains (periodic)."""
    c = len(chain_theta)
    out = np.zeros((len(theta), c))
    if c == 1:
        out[:] = 1.0
        return out
    theta = np.mod(theta, 2 * np.pi)
    ext = np.concatenate([chain_theta, [chain_theta[0] + 2 * np.pi]])
    shifted = np.where(theta < chain_theta[0], theta + 2 * np.pi, theta)
    seg = np.clip(np.searchsorted(ext, shifted, side="right") - 1, 0, c - 1)
    t = (shifted - ext[seg]) / (ext[seg + 1] - ext[seg])
    rows = np.arange(len(theta))
    out[rows, seg] = 1.0 - t
    out[rows, (seg + 1) % c] += t
    return out


def chain_joint_params(length: float, count: int) -> np.ndarray:
    """(count,) arc parameters of `count` joints along a strand of `length`: the root at 0, the
    rest evenly spaced, the last one a segment short of the tip."""
    return np.arange(count) * (length / count)


def sample_polyline(points: np.ndarray, params: np.ndarray) -> np.ndarray:
    """(K, 3) points at arc parameters params (K,) along points (M, 3)."""
    s = arc_length(points)
    return np.stack([np.interp(params, s, points[:, k]) for k in range(3)], axis=1)

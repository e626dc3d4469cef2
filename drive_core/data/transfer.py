"""Label transfer: carry a rigged mesh's skeleton and weights onto a separately obtained
Gaussian cloud of the same character (for example one generated or reconstructed from it).

The mesh surface is sampled area-uniformly and registered to the cloud by a trimmed, scaled
ICP (`register_similarity`): a similarity x -> s·R·x + t, started from robust centroids and
RMS radii (identity rotation, so the two must already face roughly the same way: tens of
degrees, not a half turn), then refined by alternating nearest neighbours in both directions
with a closed-form similarity fit (Umeyama) on the best `trim` fraction of each direction's
pairs. Trimming in both directions tolerates floaters in the cloud and mesh parts the cloud
lacks. Joints are mapped by the found transform; each Gaussian takes the weights of the
nearest surface sample (whose weights are its triangle's corners blended barycentrically).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from drive_core.errors import DriveValueError
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton
from drive_core.sparse_weights import barycentric_rows
from drive_core.io.mesh import mesh_to_gaussians


@dataclass(frozen=True)
class Similarity:
    """x' = scale · rotation @ x + translation. scale: float > 0; rotation: (3, 3) float64
    proper rotation; translation: (3,) float64."""

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) float64 mapped points."""
        return self.scale * np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation

    def apply_inverse(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) float64 points mapped back."""
        return (np.asarray(points, dtype=np.float64) - self.translation) @ self.rotation / self.scale

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 affine matrix (column vectors)."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.scale * self.rotation, self.translation
        return m


@dataclass(frozen=True)
class Registration:
    """transform: source -> target; rms: trimmed RMS pair distance at the end (target units);
    iterations run; converged: the trimmed RMS stopped changing before max_iterations."""

    transform: Similarity
    rms: float
    iterations: int
    converged: bool


def fit_similarity(source: np.ndarray, target: np.ndarray) -> Similarity:
    """Least-squares similarity taking paired points source (K, 3) onto target (K, 3) (Umeyama 1991)."""
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    s, t = source - mu_s, target - mu_t
    u, sigma, vt = np.linalg.svd(t.T @ s / len(s))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0])
    rotation = u @ d @ vt
    var_s = float((s * s).sum(axis=1).mean())
    if var_s <= 0:
        raise DriveValueError("cannot fit a similarity to coincident points")
    scale = float(np.trace(np.diag(sigma) @ d)) / var_s
    return Similarity(scale, rotation, mu_t - scale * rotation @ mu_s)


def _robust_frame(points: np.ndarray, keep: float) -> tuple[np.ndarray, float]:
    """Centre and RMS radius of the `keep` fraction of points nearest the median."""
    centre = np.median(points, axis=0)
    dist = np.linalg.norm(points - centre, axis=1)
    inner = points[dist <= np.quantile(dist, keep)]
    centre = inner.mean(axis=0)
    return centre, float(np.sqrt(((inner - centre) ** 2).sum(axis=1).mean()))


def _best(dist: np.ndarray, keep: float) -> np.ndarray:
    """Indices of the `keep` fraction of smallest distances (at least 3)."""
    k = max(3, int(round(keep * len(dist))))
    return np.argpartition(dist, min(k, len(dist)) - 1)[:k]


def register_similarity(source: np.ndarray, target: np.ndarray, trim: float = 0.8, max_iterations: int = 100,
                        tolerance: float = 1e-5, max_points: int = 8000,
                        seed: int | np.random.Generator = 0) -> Registration:
    """Trimmed, scaled ICP taking the point set source (N, 3) onto target (M, 3).

    trim: fraction of each direction's nearest-neighbour pairs used per iteration (0 < trim ≤ 1).
    Stops when the trimmed RMS changes by less than `tolerance` × the target's RMS radius.
    Sets larger than max_points are randomly subsampled (by `seed`) for speed.
    """
    src, tgt = np.asarray(source, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or tgt.ndim != 2 or tgt.shape[1] != 3 or min(len(src), len(tgt)) < 3:
        raise DriveValueError(f"registration needs two (N, 3) point sets of at least 3 points, got {src.shape}, "
                              f"{tgt.shape}")
    if not 0 < trim <= 1:
        raise DriveValueError(f"trim must be in (0, 1], got {trim}")
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(tgt))):
        raise DriveValueError("registration points contain NaN or infinity")
    rng = np.random.default_rng(seed)
    src, tgt = (p[rng.choice(len(p), max_points, replace=False)] if len(p) > max_points else p for p in (src, tgt))
    c_s, r_s = _robust_frame(src, trim)
    c_t, r_t = _robust_frame(tgt, trim)
    if r_s <= 0 or r_t <= 0:
        raise DriveValueError("cannot register a point set with no extent")
    scale = r_t / r_s
    transform = Similarity(scale, np.eye(3), c_t - scale * c_s)
    src_tree, tgt_tree = cKDTree(src), cKDTree(tgt)
    previous, rms = np.inf, np.inf
    for iteration in range(1, max_iterations + 1):
        d_fwd, j_fwd = tgt_tree.query(transform.apply(src))
        d_bwd, i_bwd = src_tree.query(transform.apply_inverse(tgt))
        fwd, bwd = _best(d_fwd, trim), _best(d_bwd, trim)
        rms = float(np.sqrt(np.mean(np.concatenate([d_fwd[fwd], d_bwd[bwd] * transform.scale]) ** 2)))
        transform = fit_similarity(np.concatenate([src[fwd], src[i_bwd[bwd]]]),
                                   np.concatenate([tgt[j_fwd[fwd]], tgt[bwd]]))
        if abs(previous - rms) < tolerance * r_t:
            return Registration(transform, rms, iteration, True)
        previous = rms
    return Registration(transform, rms, max_iterations, False)


@dataclass(frozen=True)
class Transfer:
    """skeleton: the mesh's joints in the target's frame; skin: weights over the target
    points (skin.points == target); registration: the mesh -> target fit."""

    skeleton: Skeleton
    skin: SkinWeights
    registration: Registration


def transfer_labels(vertices: np.ndarray, faces: np.ndarray, skeleton: Skeleton, skin: SkinWeights,
                    target: np.ndarray, n_samples: int = 50_000, trim: float = 0.8,
                    seed: int | np.random.Generator = 0) -> Transfer:
    """Register a rigged mesh (vertices (V, 3), faces (F, 3), skeleton, skin over the vertices)
    to target points (M, 3), e.g. Gaussian means, and carry its joints and weights over.
    The same seed gives the same result."""
    import trimesh


    vertices = np.asarray(vertices, dtype=np.float64)
    if len(skin) != len(vertices):
        raise DriveValueError(f"the skin covers {len(skin)} points but the mesh has {len(vertices)} vertices")
    samples = mesh_to_gaussians(trimesh.Trimesh(vertices, np.asarray(faces), process=False), n_splats=n_samples,
                                seed=seed)
    corners = np.asarray(faces)[samples.face_index]
    index, weight = barycentric_rows(skin.joint_index, skin.joint_weight, corners, samples.barycentric, len(skeleton))
    points = np.einsum("nk,nkj->nj", samples.barycentric.astype(np.float64), vertices[corners])
    target = np.asarray(target, dtype=np.float64)
    registration = register_similarity(points, target, trim=trim, seed=seed)
    _, nearest = cKDTree(points).query(registration.transform.apply_inverse(target))
    return Transfer(skeleton.transformed(registration.transform.matrix()),
                    SkinWeights(target, index[nearest], weight[nearest]), registration)

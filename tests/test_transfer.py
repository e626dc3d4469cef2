"""Label transfer: the trimmed, scaled ICP recovers a known similarity despite noise and
outliers, and the transferred joints and weights match the ground truth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from drive_core.data.transfer import Similarity, fit_similarity, register_similarity, transfer_labels
from drive_core.errors import DriveValueError
from drive_core.io.mesh import mesh_to_gaussians
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton
from drive_core.sparse_weights import barycentric_rows

# an asymmetric toy character (one arm, legs of different length, head forward): box parts
# (centre, size) 2 cm apart, each hard-bound to its joint, so the shape fixes the rotation and
# every surface point has one right joint
PARTS = {
    "hips": ((0.0, 0.9, 0.0), (0.35, 0.2, 0.2)),
    "chest": ((0.0, 1.27, 0.0), (0.4, 0.5, 0.22)),
    "head": ((0.0, 1.70, 0.06), (0.2, 0.25, 0.24)),
    "arm": ((0.47, 1.4, 0.0), (0.5, 0.1, 0.1)),
    "leg_l": ((0.1, 0.43, 0.0), (0.12, 0.7, 0.12)),
    "leg_r": ((-0.1, 0.48, 0.05), (0.12, 0.6, 0.12)),
}
PARENTS = (-1, 0, 1, 1, 0, 0)


def character():
    """vertices (V, 3), faces (F, 3), skeleton and skin over the vertices."""
    meshes = []
    for centre, size in PARTS.values():
        box = trimesh.creation.box(extents=size).subdivide().subdivide()
        box.apply_translation(centre)
        meshes.append(box)
    vertices = np.concatenate([m.vertices for m in meshes])
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets)])
    owner = np.repeat(np.arange(len(meshes)), [len(m.vertices) for m in meshes])
    skeleton = Skeleton(tuple(PARTS), np.array(PARENTS), np.array([c for c, _ in PARTS.values()]), ("body",) * 6)
    index = np.zeros((len(vertices), 4), np.int32)
    weight = np.zeros((len(vertices), 4), np.float32)
    index[:, 0], weight[:, 0] = owner, 1.0
    return vertices, faces, skeleton, SkinWeights(vertices, index, weight)


def random_similarity(rng: np.random.Generator) -> Similarity:
    axis = rng.normal(size=3)
    angle = np.deg2rad(rng.uniform(5.0, 25.0))
    rotation = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
    return Similarity(float(rng.uniform(0.5, 2.0)), rotation, rng.uniform(-2.0, 2.0, size=3))


def observed_cloud(seed: int, n: int = 12000, noise: float = 0.003, outliers: float = 0.1):
    """A separately sampled, transformed, noisy cloud of the character with outliers.

    Returns (points (M, 3), true transform, ground-truth main joint (M,), -1 for outliers)."""
    rng = np.random.default_rng(seed)
    vertices, faces, skeleton, skin = character()
    samples = mesh_to_gaussians(trimesh.Trimesh(vertices, faces, process=False), n_splats=n, seed=seed + 1000)
    idx, w = barycentric_rows(skin.joint_index, skin.joint_weight, faces[samples.face_index], samples.barycentric,
                              len(skeleton))
    truth = random_similarity(rng)
    size = float(np.ptp(vertices, axis=0).max())
    points = truth.apply(samples.gaussians.means) + rng.normal(scale=noise * size * truth.scale, size=(n, 3))
    lo, hi = points.min(axis=0), points.max(axis=0)
    junk = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(int(outliers * n), 3))
    labels = np.concatenate([idx[np.arange(n), w.argmax(axis=1)], np.full(len(junk), -1)])
    return np.concatenate([points, junk]), truth, labels


def rotation_error_degrees(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.rad2deg(Rotation.from_matrix(a @ b.T).magnitude()))


def test_fit_similarity_is_exact_on_exact_pairs():
    rng = np.random.default_rng(0)
    truth = random_similarity(rng)
    src = rng.normal(size=(50, 3))
    got = fit_similarity(src, truth.apply(src))
    assert got.scale == pytest.approx(truth.scale, rel=1e-9)
    np.testing.assert_allclose(got.rotation, truth.rotation, atol=1e-9)
    np.testing.assert_allclose(got.translation, truth.translation, atol=1e-9)
    np.testing.assert_allclose(got.apply_inverse(got.apply(src)), src, atol=1e-9)
    np.testing.assert_allclose(got.matrix()[:3, :3], truth.scale * truth.rotation, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_icp_recovers_a_known_similarity_despite_noise_and_outliers(seed):
    vertices, faces, _, _ = character()
    source = mesh_to_gaussians(trimesh.Trimesh(vertices, faces, process=False), n_splats=15000, seed=7).gaussians.means
    target, truth, _ = observed_cloud(seed)
    reg = register_similarity(source, target)
    size = float(np.ptp(vertices, axis=0).max()) * truth.scale
    assert reg.converged
    assert rotation_error_degrees(reg.transform.rotation, truth.rotation) < 1.0
    assert abs(reg.transform.scale / truth.scale - 1) < 0.01
    # compare where the two transforms put the character's centre (the translation alone mixes in rotation)
    centre = vertices.mean(axis=0, keepdims=True)
    assert np.linalg.norm(reg.transform.apply(centre) - truth.apply(centre)) < 0.01 * size
    assert np.linalg.norm(reg.transform.translation - truth.translation) < 0.01 * size + 0.01 * np.linalg.norm(
        truth.translation)


@pytest.mark.parametrize("seed", [4, 5])
def test_transferred_joints_and_weights_match_the_ground_truth(seed):
    vertices, faces, skeleton, skin = character()
    target, truth, labels = observed_cloud(seed)
    result = transfer_labels(vertices, faces, skeleton, skin, target, n_samples=20000, seed=seed)
    size = float(np.ptp(vertices, axis=0).max()) * truth.scale
    assert np.abs(result.skeleton.positions - truth.apply(skeleton.positions)).max() < 0.01 * size
    assert result.skeleton.names == skeleton.names
    np.testing.assert_array_equal(result.skin.points, target.astype(np.float32))
    main = result.skin.joint_index[np.arange(len(target)), result.skin.joint_weight.argmax(axis=1)]
    inliers = labels >= 0
    assert (main[inliers] == labels[inliers]).mean() > 0.97
    np.testing.assert_allclose(result.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)


def test_transfer_is_deterministic_for_a_seed():
    vertices, faces, skeleton, skin = character()
    target, _, _ = observed_cloud(6, n=3000)
    a = transfer_labels(vertices, faces, skeleton, skin, target, n_samples=5000, seed=1)
    b = transfer_labels(vertices, faces, skeleton, skin, target, n_samples=5000, seed=1)
    np.testing.assert_array_equal(a.skin.joint_index, b.skin.joint_index)
    np.testing.assert_array_equal(a.skeleton.positions, b.skeleton.positions)


def test_bad_inputs_are_rejected():
    pts = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(DriveValueError, match="trim"):
        register_similarity(pts, pts, trim=0.0)
    with pytest.raises(DriveValueError, match=r"\(N, 3\)"):
        register_similarity(pts[:, :2], pts)
    with pytest.raises(DriveValueError, match="NaN"):
        register_similarity(np.full((5, 3), np.nan), pts)
    with pytest.raises(DriveValueError, match="no extent"):
        register_similarity(np.zeros((5, 3)), pts)
    vertices, faces, skeleton, skin = character()
    with pytest.raises(DriveValueError, match="skin covers"):
        transfer_labels(vertices[:-1], faces[:10], skeleton, skin, pts)

"""The numpy LBS of Gaussians (drive_core/animation/lbs.py) against its formula and the GLSL hook."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from drive_core.animation import lbs
from drive_core.pose import skeleton_motion, skinning_matrices
from drive_core.data.synthetic import generate_character
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.ply import read_ply, write_ply
from drive_core.render import twin
from drive_core.render.camera import Camera
from drive_core.rotation import axis_angle_matrix, matrix_to_quat, quat_to_matrix
from drive_core.sh import sh_rotation_matrices, sh_to_rgb

CAMERA = Camera.looking_at(eye=(1.2, 1.2, 3.0), target=(0.0, 0.8, 0.0), width=320, height=240, fov_y=math.radians(45))


@pytest.fixture(scope="module")
def character():
    return generate_character(3, n_splats=3000)


def random_gaussians(n: int, seed: int, sh_coeffs: int = 16) -> Gaussians:
    rng = np.random.default_rng(seed)
    return Gaussians(
        means=rng.uniform(-0.8, 0.8, size=(n, 3)), log_scales=rng.uniform(-4.0, -2.0, size=(n, 3)),
        quats=rng.normal(size=(n, 4)), opacity_logits=rng.normal(size=n) * 2,
        sh=rng.normal(size=(n, sh_coeffs, 3)) * 0.3,
        extras={"nx": np.ones(n), "ny": np.zeros(n), "nz": np.zeros(n), "label": np.arange(n, dtype=np.float32)},
    )


def rigid(axis, degrees: float, translation=(0.0, 0.0, 0.0), scale: float = 1.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = scale * axis_angle_matrix(axis, math.radians(degrees))
    m[:3, 3] = translation
    return m


def random_skin(n: int, bones: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) distinct joint indices and (N, 4) weights summing to 1, some rows one-hot."""
    rng = np.random.default_rng(seed)
    index = np.stack([rng.permutation(bones)[:4] for _ in range(n)]).astype(np.int32)
    weight = rng.dirichlet(np.ones(4) * 0.7, size=n)
    weight[: n // 5] = [1.0, 0.0, 0.0, 0.0]
    return index, weight.astype(np.float32)


def posed_character_bones(character) -> np.ndarray:
    """(J, 4, 4) skinning matrices of a pose that bends an elbow, a knee and a hip, raises an arm,
    turns the spine and head and moves the root."""
    sk = character.skeleton
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (1, len(sk), 1))
    for name, axis, degrees in (("J_Bip_L_LowerArm", (0, 1, 0), -90), ("J_Bip_R_UpperArm", (0, 0, 1), 70),
                                ("J_Bip_C_Spine", (0, 1, 0), 20), ("J_Bip_C_Head", (1, 0, 0), -25),
                                ("J_Bip_L_UpperLeg", (1, 0, 0), -40), ("J_Bip_R_LowerLeg", (1, 0, 0), 60)):
        rot[0, sk.index(name)] = matrix_to_quat(axis_angle_matrix(axis, math.radians(degrees)))
    root = sk.positions[:1] + np.array([[0.05, -0.03, 0.1]])
    return skinning_matrices(skeleton_motion(sk, rot, root), sk)[0]


# ------------------------------------------------------------------ numpy
def test_means_and_covariances_follow_the_blended_affine_map():
    g = random_gaussians(400, seed=1)
    rng = np.random.default_rng(2)
    bones = np.tile(np.eye(4), (5, 1, 1))
    bones[:, :3, :] = rng.normal(size=(5, 3, 4))  # general affine bones: shear and non-uniform scale
    index, weight = random_skin(len(g), 5, seed=3)
    out = lbs.skin_gaussians(g, bones, index, weight)
    a = sum(weight[:, k, None, None].astype(np.float64) * bones[index[:, k]] for k in range(4))
    a3 = a[:, :3, :3]
    means = np.einsum("nij,nj->ni", a3, g.means) + a[:, :3, 3]
    np.testing.assert_allclose(out.means, means, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(lbs.skin_points(g.means, bones, index, weight), out.means)
    cov = a3 @ g.covariances() @ a3.transpose(0, 2, 1)
    scale = np.abs(cov).max(axis=(1, 2), keepdims=True)
    assert (np.abs(out.covariances() - cov) / scale).max() < 1e-5
    r = quat_to_matrix(out.quats.astype(np.float64))
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-6)
    np.testing.assert_array_equal(out.opacity_logits, g.opacity_logits)
    np.testing.assert_array_equal(out.extras["label"], g.extras["label"])
    # file normals turn with the rotation of A3 (scipy's polar factor where that is proper)
    proper = np.linalg.det(a3) > 0
    assert proper.sum() > 100
    polar = np.stack([scipy.linalg.polar(m)[0] for m in a3[proper]])
    normals = np.stack([out.extras[k] for k in ("nx", "ny", "nz")], axis=1)
    np.testing.assert_allclose(normals[proper], polar[:, :, 0], atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(lbs.polar_rotations(a3)), 1.0, atol=1e-9)


def test_sh_are_turned_by_the_polar_rotation_of_the_blend():
    g = random_gaussians(300, seed=4)
    bones = np.stack([rigid((0, 1, 0), 0), rigid((1, 0, 0), 70, (0.1, 0, 0)), rigid((0, 0, 1), -50),
                      rigid((1, 1, 0), 120)])
    index, weight = random_skin(len(g), 4, seed=5)
    out = lbs.skin_gaussians(g, bones, index, weight)
    a3 = lbs.blend_matrices(bones, index, weight)[:, :3, :3]
    polar = np.stack([scipy.linalg.polar(m)[0] for m in a3])  # A3 = R P
    np.testing.assert_allclose(lbs.polar_rotations(a3), polar, atol=1e-9)
    dirs = np.random.default_rng(6).normal(size=(len(g), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    rest_dirs = np.einsum("nji,nj->ni", polar, dirs)  # Rᵀ d
    np.testing.assert_allclose(sh_to_rgb(out.sh, dirs), sh_to_rgb(g.sh, rest_dirs), atol=1e-5)
    # one bone (A3 a rotation): Rᵀ d is the hook's normalize(A3ᵀ d)
    one_hot = weight[:, 0] == 1.0
    hook = np.einsum("nji,nj->ni", a3, dirs)
    hook /= np.linalg.norm(hook, axis=1, keepdims=True)
    np.testing.assert_allclose(rest_dirs[one_hot], hook[one_hot], atol=1e-12)
    # the vectorised band matrices are drive_core.sh's, splat by splat
    for n in range(5):
        ref = g.sh[n].astype(np.float64)
        for band, d in enumerate(sh_rotation_matrices(polar[n], 3), start=1):
            ref[band * band:(band + 1) ** 2] = d @ ref[band * band:(band + 1) ** 2]
        np.testing.assert_allclose(lbs.rotate_sh(g.sh[n:n + 1], polar[n:n + 1])[0], ref, atol=1e-10)


def test_rest_pose_leaves_the_character_unchanged(character):
    sk, g, skin = character.skeleton, character.gaussians, character.skin
    bones = skinning_matrices(skeleton_motion(sk), sk)[0]
    np.testing.assert_allclose(bones, np.tile(np.eye(4), (len(sk), 1, 1)), atol=1e-6)
    out = lbs.skin_gaussians(g, bones, skin.joint_index, skin.joint_weight)
    np.testing.assert_allclose(out.means, g.means, atol=2e-6)
    cov, ref = out.covariances(), g.covariances()
    assert (np.abs(cov - ref) / np.abs(ref).max(axis=(1, 2), keepdims=True)).max() < 1e-5
    np.testing.assert_array_equal(out.sh, g.sh)
    np.testing.assert_array_equal(out.opacity_logits, g.opacity_logits)


def test_bending_the_left_elbow_turns_the_hand_about_the_elbow(character):
    sk, g, skin = character.skeleton, character.gaussians, character.skin
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (1, len(sk), 1))
    elbow_joint = sk.index("J_Bip_L_LowerArm")
    half = math.radians(-90.0) / 2  # -90° about +Y: the forearm (along +X) swings forward to +Z
    rot[0, elbow_joint] = [math.cos(half), 0.0, math.sin(half), 0.0]
    bones = skinning_matrices(skeleton_motion(sk, rot), sk)[0]
    out = lbs.skin_gaussians(g, bones, skin.joint_index, skin.joint_weight)

    below = np.zeros(len(sk), dtype=bool)  # the elbow joint and everything under it
    for j in range(len(sk)):
        below[j] = j == elbow_joint or (sk.parents[j] >= 0 and below[sk.parents[j]])
    used = skin.joint_weight > 0
    hand = np.all(below[skin.joint_index] | ~used, axis=1)
    still = np.all(~below[skin.joint_index] | ~used, axis=1)
    assert hand.sum() > 30 and still.sum() > 2000
    elbow = sk.positions[elbow_joint].astype(np.float64)
    d = g.means[hand].astype(np.float64) - elbow
    expected = elbow + np.stack([-d[:, 2], d[:, 1], d[:, 0]], axis=1)  # (x, y, z) -> (-z, y, x)
    np.testing.assert_allclose(out.means[hand], expected, atol=2e-6)
    assert np.median(out.means[hand][:, 2] - elbow[2]) > 0.1  # the forearm and hand are now in front of the elbow
    turn = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    cov = turn @ g.covariances()[hand] @ turn.T
    assert np.abs(out.covariances()[hand] - cov).max() < 1e-5 * np.abs(cov).max()
    np.testing.assert_allclose(out.means[still], g.means[still], atol=2e-6)


def test_skinned_gaussians_round_trip_through_ply(character, tmp_path):
    g, skin = character.gaussians, character.skin
    out = lbs.skin_gaussians(g, posed_character_bones(character), skin.joint_index, skin.joint_weight)
    path = tmp_path / "posed.ply"
    write_ply(path, out)
    back = read_ply(path)
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        assert np.all(np.isfinite(getattr(back, name))), name
    r = quat_to_matrix(back.quats.astype(np.float64))
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.tile(np.eye(3), (len(back), 1, 1)), atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-6)
    np.testing.assert_array_equal(back.means, out.means)
    cov = out.covariances()
    assert (np.abs(back.covariances() - cov) / np.abs(cov).max(axis=(1, 2), keepdims=True)).max() < 1e-5


def test_bad_skin_arrays_are_rejected():
    g = random_gaussians(10, seed=0, sh_coeffs=1)
    bones = np.tile(np.eye(4), (2, 1, 1))
    index, weight = np.zeros((10, 4), dtype=np.int32), np.tile([1.0, 0, 0, 0], (10, 1))
    for args in ((bones[:, :3], index, weight), (bones, index + 2, weight), (bones, index[:5], weight),
                 (bones, index.astype(np.float32), weight)):
        with pytest.raises(DriveValueError):
            lbs.skin_gaussians(g, *args)


# ------------------------------------------------------------------ against the GLSL hook
def gpu_prepared(ctx, g: Gaussians, bones, index, weight) -> dict[str, np.ndarray]:
    from drive_core.render.offscreen import OffscreenTarget
    from drive_core.render.splat_renderer import SplatRenderer

    renderer = SplatRenderer(ctx)
    target = OffscreenTarget(ctx, CAMERA.width, CAMERA.height)
    try:
        renderer.set_gaussians(g)
        renderer.set_skin(index, weight)
        renderer.set_bone_matrices(bones)
        target.begin((0.0, 0.0, 0.0, 0.0))
        renderer.render(CAMERA)
        return renderer.prepared_arrays()
    finally:
        target.release()
        renderer.release()


def max_errors(gpu: dict, ref: dict) -> dict[str, float]:
    """Per quantity over the visible splats: |gpu - ref| / max(|ref|, 1), the conic relative to its
    own largest entry (its entries can be far below 1)."""
    vis = ref["visible"]
    out = {}
    for key in ("center", "radius", "color", "depth"):
        out[key] = float((np.abs(gpu[key][vis] - ref[key][vis]) / np.maximum(np.abs(ref[key][vis]), 1.0)).max())
    conic = ref["conic"][vis]
    out["conic"] = float((np.abs(gpu["conic"][vis] - conic) / np.abs(conic).max(axis=1, keepdims=True)).max())
    return out


@pytest.mark.gl
def test_gpu_hook_matches_cpu_skinning_on_a_posed_character(gl_ctx, character):
    g, skin = character.gaussians, character.skin
    bones = posed_character_bones(character)
    gpu = gpu_prepared(gl_ctx, g, bones, skin.joint_index, skin.joint_weight)
    ref = twin.prepare(lbs.skin_gaussians(g, bones, skin.joint_index, skin.joint_weight), CAMERA)
    np.testing.assert_array_equal(gpu["visible"], ref["visible"])
    assert ref["visible"].sum() > 2500
    errors = max_errors(gpu, ref)
    assert max(errors.values()) < 1e-4, errors
    rest = twin.prepare(g, CAMERA)
    moved = np.linalg.norm(ref["center"] - rest["center"], axis=1)
    assert np.percentile(moved, 90) > 10.0  # the pose visibly moved much of the character


@pytest.mark.gl
def test_gpu_hook_matches_cpu_skinning_with_view_dependent_colour(gl_ctx):
    """Degree-3 SH: bones blended here share their rotation (up to a uniform scale), so A3 is a
    scaled rotation and both paths take the view direction to the rest frame identically."""
    g = random_gaussians(2000, seed=8)
    bones = np.stack([rigid((0, 1, 0), 50), rigid((0, 1, 0), 50, (0.2, -0.1, 0.3)),
                      rigid((1, 0, 1), -70, (0.0, 0.2, 0.0), 1.3), rigid((1, 0, 1), -70, (-0.3, 0.0, 0.1), 1.3)])
    rng = np.random.default_rng(9)
    pair = rng.integers(0, 2, size=len(g))
    w = rng.uniform(0, 1, size=len(g))
    index = np.stack([2 * pair, 2 * pair + 1, 2 * pair, 2 * pair], axis=1).astype(np.int32)
    weight = np.stack([w, 1 - w, np.zeros_like(w), np.zeros_like(w)], axis=1).astype(np.float32)
    gpu = gpu_prepared(gl_ctx, g, bones, index, weight)
    ref = twin.prepare(lbs.skin_gaussians(g, bones, index, weight), CAMERA)
    np.testing.assert_array_equal(gpu["visible"], ref["visible"])
    assert ref["visible"].sum() > 1000
    errors = max_errors(gpu, ref)
    assert max(errors.values()) < 1e-4, errors

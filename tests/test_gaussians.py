import numpy as np
import pytest

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rotation import axis_angle_matrix, matrix_to_quat, quat_to_matrix
from drive_core.sh import SH_C0, sh_basis, sh_to_rgb


def random_set(n=64, k=16, seed=0):
    rng = np.random.default_rng(seed)
    return Gaussians(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 0.3 - 2, rng.normal(size=(n, 4)),
                     rng.normal(size=n), rng.normal(size=(n, k, 3)) * 0.3)


def similarity(scale=1.7, angle=0.8, axis=(1, 2, 3), offset=(0.5, -1.0, 2.0)):
    m = np.eye(4)
    m[:3, :3] = scale * axis_angle_matrix(axis, angle)
    m[:3, 3] = offset
    return m


def test_activations_match_their_formulas():
    g = random_set()
    np.testing.assert_allclose(g.scales, np.exp(g.log_scales), rtol=1e-6)
    np.testing.assert_allclose(g.opacities, 1 / (1 + np.exp(-g.opacity_logits)), rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(g.unit_quats, axis=1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(g.base_colors, np.clip(0.5 + SH_C0 * g.sh[:, 0], 0, 1), rtol=1e-6)
    assert g.sh_degree == 3


def test_covariance_is_r_s2_rt_and_symmetric_positive_definite():
    g = random_set()
    cov = g.covariances()
    r = quat_to_matrix(g.quats)
    s = np.exp(g.log_scales.astype(np.float64))
    i = 5
    np.testing.assert_allclose(cov[i], r[i] @ np.diag(s[i] ** 2) @ r[i].T, rtol=1e-9)
    np.testing.assert_allclose(cov, cov.transpose(0, 2, 1), atol=1e-12)
    assert (np.linalg.eigvalsh(cov) > 0).all()


def test_quaternion_matrix_round_trip_up_to_sign():
    q = np.random.default_rng(1).normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = matrix_to_quat(quat_to_matrix(q))
    same = np.minimum(np.abs(back - q).max(axis=1), np.abs(back + q).max(axis=1))
    assert same.max() < 1e-9


@pytest.mark.parametrize("kind", ["similarity", "affine"])
def test_transform_moves_means_and_covariances_exactly(kind):
    g = random_set()
    m = similarity()
    if kind == "affine":
        m[:3, :3] = np.diag([1.0, 2.5, 0.4]) @ m[:3, :3]
    h = g.transformed(m)
    a = m[:3, :3]
    np.testing.assert_allclose(h.means, g.means @ a.T + m[:3, 3], rtol=1e-5, atol=1e-5)
    expected = np.einsum("ij,njk,lk->nil", a, g.covariances(), a)
    np.testing.assert_allclose(h.covariances(), expected, rtol=1e-4, atol=1e-6 * np.abs(expected).max())


def test_transform_rotates_view_dependent_colour_with_the_splat():
    g = random_set()
    m = similarity(scale=1.0)
    rot = m[:3, :3]
    h = g.transformed(m)
    dirs = np.random.default_rng(2).normal(size=(len(g), 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # seen from the rotated direction, the rotated splat has the original's colour
    np.testing.assert_allclose(sh_to_rgb(h.sh, dirs @ rot.T), sh_to_rgb(g.sh, dirs), atol=1e-5)


def test_transform_inverse_round_trip():
    g = random_set()
    m = similarity()
    back = g.transformed(m).transformed(np.linalg.inv(m))
    np.testing.assert_allclose(back.means, g.means, atol=1e-5)
    np.testing.assert_allclose(back.covariances(), g.covariances(), atol=1e-6)
    np.testing.assert_allclose(back.sh, g.sh, atol=1e-5)


def test_subset_and_concat_keep_every_field_and_extras():
    g = random_set(10, k=4).replace(extras={"nx": np.arange(10.0)})
    a, b = g.subset(slice(0, 4)), g.subset(np.arange(4, 10))
    c = Gaussians.concat([a, b])
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        np.testing.assert_array_equal(getattr(c, name), getattr(g, name))
    np.testing.assert_array_equal(c.extras["nx"], np.arange(10.0))
    mixed = Gaussians.concat([random_set(3, k=1), random_set(2, k=16)])
    assert mixed.sh.shape == (5, 16, 3) and np.all(mixed.sh[:3, 1:] == 0)
    assert len(g.subset(g.opacities > 2)) == 0


def test_canonical_frame_puts_feet_at_zero_height_one_centred_and_inverts():
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.3, 2.0, 4.0], [0.5, 3.8, 4.4], size=(5000, 3))
    g = Gaussians.from_activated(pts, np.full((5000, 3), 0.01), np.tile([1.0, 0, 0, 0], (5000, 1)),
                                 np.full(5000, 0.9), colors=np.full((5000, 3), 0.5))
    frame = g.canonical_frame(trim=0.0)
    c = frame.to_canonical(pts)
    assert abs(c[:, 1].min()) < 1e-5 and abs(c[:, 1].max() - 1.0) < 1e-5
    assert abs(c[:, 0].min() + c[:, 0].max()) < 1e-5 and abs(c[:, 2].min() + c[:, 2].max()) < 1e-5
    np.testing.assert_allclose(frame.to_file(c), pts, atol=1e-5)
    np.testing.assert_allclose(frame.inverse_matrix @ frame.matrix, np.eye(4), atol=1e-12)
    moved = g.transformed(frame.matrix)
    np.testing.assert_allclose(moved.means, c, atol=1e-5)


def test_canonical_frame_ignores_faint_floaters():
    rng = np.random.default_rng(4)
    body = rng.uniform([-0.2, 0, -0.1], [0.2, 1.7, 0.1], size=(4000, 3))
    floaters = rng.uniform(-20, 20, size=(5, 3))
    pts = np.concatenate([body, floaters])
    opac = np.concatenate([np.full(4000, 0.9), np.full(5, 0.01)])
    g = Gaussians.from_activated(pts, np.full((4005, 3), 0.01), np.tile([1.0, 0, 0, 0], (4005, 1)), opac,
                                 colors=np.full((4005, 3), 0.5))
    assert abs(g.canonical_frame().scale - 1 / 1.7) < 0.01


def test_a_median_centred_frame_stays_on_the_body_beside_a_long_prop():
    """A 1.7-high body 0.4 x 0.2 wide holding a staff 1.2 long forward (+z): the bounds' centre
    lies 0.5 in front of the body (0.29 of the height); the median frame centres the body."""
    rng = np.random.default_rng(5)
    body = rng.uniform([-0.2, 0, -0.1], [0.2, 1.7, 0.1], size=(8000, 3))
    staff = np.stack([np.full(600, 0.25), np.full(600, 1.0), rng.uniform(0.0, 1.2, 600)], axis=1)
    pts = np.concatenate([body, staff])
    g = Gaussians.from_activated(pts, np.full((len(pts), 3), 0.01), np.tile([1.0, 0, 0, 0], (len(pts), 1)),
                                 np.full(len(pts), 0.9), colors=np.full((len(pts), 3), 0.5))
    median = np.median(pts, axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert g.centre_shift(trim=0.0) == pytest.approx(np.hypot(*(median - (lo + hi) / 2)[[0, 2]]) / (hi[1] - lo[1]), rel=1e-5)
    assert g.centre_shift(trim=0.0) > 0.25
    c = g.canonical_frame(trim=0.0, centre="median").to_canonical(body)
    assert abs(float(np.median(c[:, 0]))) < 0.02 and abs(float(np.median(c[:, 2]))) < 0.02
    assert abs(c[:, 1].min()) < 1e-5 and g.canonical_frame(trim=0.0, centre="median").scale == pytest.approx(1 / (hi[1] - lo[1]))
    c = g.canonical_frame(trim=0.0).to_canonical(pts)
    assert abs(c[:, 2].min() + c[:, 2].max()) < 1e-5  # the bounds frame, as before
    with pytest.raises(DriveValueError, match="centre"):
        g.canonical_frame(centre="middle")


def test_bad_shapes_and_empty_sets_raise_drive_errors():
    with pytest.raises(DriveValueError, match="quats"):
        Gaussians(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((2, 4)), np.zeros(3), np.zeros((3, 1, 3)))
    with pytest.raises(DriveValueError, match="SH"):
        Gaussians(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 4)), np.zeros(3), np.zeros((3, 5, 3)))
    empty = random_set().subset(slice(0, 0))
    with pytest.raises(DriveValueError):
        empty.canonical_frame()
    with pytest.raises(DriveValueError):
        random_set().transformed(np.zeros((4, 4)))


def test_sh_basis_band_one_is_linear_in_direction():
    d = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    b = sh_basis(d, 1)
    np.testing.assert_allclose(b[0], [SH_C0, 0, 0.4886025119029199, 0], atol=1e-12)
    np.testing.assert_allclose(b[1], [SH_C0, 0, 0, -0.4886025119029199], atol=1e-12)

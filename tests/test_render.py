"""The GPU renderer against its numpy twins (drive_core/render/twin.py) on EGL/llvmpipe."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.gaussians import Gaussians
from drive_core.render.camera import Camera
from drive_core.render.gpu_sort import sort_on_gpu
from drive_core.render.offscreen import OffscreenTarget, render_images, to_uint8
from drive_core.render.splat_renderer import SplatRenderer
from drive_core.render import twin
from drive_core.rotation import axis_angle_matrix

pytestmark = pytest.mark.gl


def random_gaussians(n: int, seed: int = 0, sh_coeffs: int = 16) -> Gaussians:
    rng = np.random.default_rng(seed)
    return Gaussians(
        means=rng.uniform(-1, 1, size=(n, 3)),
        log_scales=rng.uniform(-4.0, -1.5, size=(n, 3)),
        quats=rng.normal(size=(n, 4)),
        opacity_logits=rng.normal(size=n) * 2,
        sh=rng.normal(size=(n, sh_coeffs, 3)) * 0.4,
    )


def single_splat(mean, color, opacity=0.9, scale=0.05) -> Gaussians:
    return Gaussians.from_activated(
        np.array([mean]), np.full((1, 3), scale), np.array([[1.0, 0, 0, 0]]), np.array([opacity]),
        colors=np.array([color]),
    )


CAMERA = Camera.looking_at(eye=(0.3, 0.4, 4.0), target=(0.0, 0.0, 0.0), width=320, height=240, fov_y=math.radians(45))


def gpu_prepare(ctx, g, camera, skin=None, bones=None, sort="gpu"):
    renderer = SplatRenderer(ctx, sort=sort)
    target = OffscreenTarget(ctx, camera.width, camera.height)
    try:
        renderer.set_gaussians(g)
        if skin is not None:
            renderer.set_skin(*skin)
            renderer.set_bone_matrices(bones)
        target.begin((0.0, 0.0, 0.0, 0.0))
        renderer.render(camera)
        return renderer.prepared_arrays(), target.read()
    finally:
        target.release()
        renderer.release()


def assert_close(gpu, ref, rtol=1e-4, atol=1e-4):
    scale = np.maximum(np.abs(ref), 1.0)
    err = np.abs(gpu - ref) / scale
    assert err.max() <= max(rtol, atol), f"max scaled error {err.max():.3g}"


@pytest.mark.parametrize("sh_coeffs", [1, 4, 16])
def test_prepare_matches_numpy_twin(gl_ctx, sh_coeffs):
    g = random_gaussians(3000, seed=sh_coeffs, sh_coeffs=sh_coeffs)
    gpu, _ = gpu_prepare(gl_ctx, g, CAMERA)
    ref = twin.prepare(g, CAMERA)
    np.testing.assert_array_equal(gpu["visible"], ref["visible"])
    vis = ref["visible"]
    assert vis.sum() > 1000  # most of the cloud is in view, some is culled
    assert (~vis).sum() > 0
    assert_close(gpu["center"][vis], ref["center"][vis])
    assert_close(gpu["depth"][vis], ref["depth"][vis])
    assert_close(gpu["radius"][vis], ref["radius"][vis])
    # the conic is compared relative to its own magnitude (entries can be far below 1)
    conic_scale = np.abs(ref["conic"][vis]).max(axis=1, keepdims=True)
    assert (np.abs(gpu["conic"][vis] - ref["conic"][vis]) / conic_scale).max() < 1e-4
    assert_close(gpu["color"][vis], ref["color"][vis])
    assert_close(gpu["opacity"][vis], ref["opacity"][vis])


def test_sh3_colour_depends_on_view_direction(gl_ctx):
    g = random_gaussians(200, seed=7, sh_coeffs=16)
    other = Camera.looking_at(eye=(-3.0, 1.0, 2.0), target=(0, 0, 0), width=320, height=240)
    a, _ = gpu_prepare(gl_ctx, g, CAMERA)
    b, _ = gpu_prepare(gl_ctx, g, other)
    both = a["visible"] & b["visible"]
    assert np.abs(a["color"][both] - b["color"][both]).mean() > 0.05
    assert_close(b["color"][both], twin.prepare(g, other)["color"][both])


@pytest.mark.parametrize("n,bits", [(1, 32), (777, 16), (5_000, 24), (50_000, 32), (123_457, 16), (200_000, 32)])
def test_gpu_radix_sort_equals_stable_argsort(gl_ctx, n, bits):
    rng = np.random.default_rng(n)
    keys = rng.integers(0, 2**bits, size=n, dtype=np.uint64).astype(np.uint32)
    keys[: n // 3] = keys[0]  # many duplicates: the sort must be stable
    sorted_keys, order = sort_on_gpu(gl_ctx, keys, key_bits=bits)
    expected = np.argsort(keys, kind="stable")
    np.testing.assert_array_equal(order, expected)
    np.testing.assert_array_equal(sorted_keys, keys[expected])


def test_gpu_and_cpu_sort_give_the_same_draw_order_front_to_back(gl_ctx):
    g = random_gaussians(5000, seed=3, sh_coeffs=1)
    gpu, image_gpu = gpu_prepare(gl_ctx, g, CAMERA, sort="gpu")
    cpu, image_cpu = gpu_prepare(gl_ctx, g, CAMERA, sort="cpu")
    # equal 16-bit keys may come from the visibility pass in any order; compare the depth sequence
    np.testing.assert_allclose(gpu["depth"][gpu["order"]], cpu["depth"][cpu["order"]], rtol=1e-3, atol=1e-3)
    depths = gpu["depth"][gpu["order"]]
    assert np.all(np.diff(depths) >= -1e-3 * np.ptp(depths))  # near to far
    assert np.abs(image_gpu - image_cpu).max() < 0.02


def test_single_splat_lands_on_its_projected_pixel_with_expected_colour_and_falloff(gl_ctx):
    cam = Camera.looking_at(eye=(0, 0, 5), target=(0, 0, 0), width=200, height=100, fov_y=math.radians(40))
    mean = np.array([0.5, 0.25, 0.0])
    g = single_splat(mean, color=(1.0, 0.5, 0.25), opacity=0.9, scale=0.04)
    _, image = gpu_prepare(gl_ctx, g, cam)
    f = 0.5 * 100 / math.tan(math.radians(20))
    px, py = 100 + f * 0.5 / 5, 50 - f * 0.25 / 5  # hand-computed pinhole projection
    row, col = np.unravel_index(np.argmax(image[..., 3]), image.shape[:2])
    assert abs(col + 0.5 - px) <= 1.0 and abs(row + 0.5 - py) <= 1.0
    # the pixel containing the centre: premultiplied colour = colour * α with α ≈ 0.9 there
    r, c = int(py), int(px)
    sigma_px = 0.04 * f / 5
    var = sigma_px**2 + 0.3
    d2 = (c + 0.5 - px) ** 2 + (r + 0.5 - py) ** 2
    alpha = 0.9 * math.exp(-0.5 * d2 / var)
    np.testing.assert_allclose(image[r, c, :3], np.array([1.0, 0.5, 0.25]) * alpha, atol=2e-3)
    # Gaussian falloff 3 pixels to the right of centre
    d2 = (c + 3 + 0.5 - px) ** 2 + (r + 0.5 - py) ** 2
    np.testing.assert_allclose(image[r, c + 3, 3], 0.9 * math.exp(-0.5 * d2 / var), atol=2e-3)
    # nothing far away
    assert image[:, :20, 3].max() == 0.0


def test_of_two_overlapping_splats_the_front_one_wins(gl_ctx):
    cam = Camera.looking_at(eye=(0, 0, 5), target=(0, 0, 0), width=64, height=64)
    for front_first in (True, False):
        front = single_splat((0, 0, 0.5), (1, 0, 0), opacity=0.99, scale=0.1)
        back = single_splat((0, 0, -0.5), (0, 0, 1), opacity=0.99, scale=0.1)
        g = Gaussians.concat([front, back] if front_first else [back, front])
        _, image = gpu_prepare(gl_ctx, g, cam)
        centre = image[32, 32, :3]
        assert centre[0] > 0.9 and centre[2] < 0.1 and centre[0] > 10 * centre[2], centre


def test_full_image_matches_numpy_rasterizer(gl_ctx):
    g = random_gaussians(40, seed=11, sh_coeffs=4)
    cam = Camera.looking_at(eye=(0, 0, 3.5), target=(0, 0, 0), width=96, height=72)
    g = g.replace(log_scales=np.full((40, 3), -2.5))
    _, image = gpu_prepare(gl_ctx, g, cam)
    ref = twin.rasterize(twin.prepare(g, cam), 96, 72)
    assert np.abs(image[..., :3] - ref).max() < 1e-2


def test_rgb8_frames_are_the_float_image_rounded(gl_ctx):
    """Video frames read as bytes are to_uint8 of the float image: clamped, rounded to nearest,
    over the background, row 0 at the top (a splat above the centre lands in the upper half)."""
    cloud = random_gaussians(300, seed=12, sh_coeffs=1)
    cloud = cloud.replace(means=cloud.means * 0.6)
    top = single_splat((0.0, 0.6, 0.0), (1.0, 0.2, 0.1), opacity=0.95, scale=0.12)
    g = Gaussians(*(np.concatenate([getattr(cloud, f), getattr(top, f)])
                    for f in ("means", "log_scales", "quats", "opacity_logits", "sh")))
    renderer = SplatRenderer(gl_ctx, sort="cpu")
    target = OffscreenTarget(gl_ctx, CAMERA.width, CAMERA.height)
    try:
        renderer.set_gaussians(g)
        target.begin((0.2, 0.3, 0.4, 1.0))
        renderer.render(CAMERA)
        frame, image = target.read_rgb8(), target.read()
    finally:
        target.release()
        renderer.release()
    assert frame.shape == (CAMERA.height, CAMERA.width, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame, to_uint8(image))
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100  # a real image, not the background
    red = (frame[..., 0] > 200) & (frame[..., 2] < 100)
    assert red[:CAMERA.height // 2].sum() > 10 * red[CAMERA.height // 2:].sum()


def test_lbs_hook_moves_the_image_as_the_numpy_twin_predicts(gl_ctx):
    g = random_gaussians(2000, seed=5, sh_coeffs=16)
    g = g.replace(log_scales=g.log_scales - 1.0)
    bones = np.stack([np.eye(4), np.eye(4)])
    bones[1, :3, :3] = axis_angle_matrix([0, 1, 0], 0.6)
    bones[1, :3, 3] = [0.4, -0.2, 0.1]
    rng = np.random.default_rng(0)
    joint_index = np.tile([0, 1, 0, 0], (len(g), 1))
    w = rng.uniform(0, 1, size=len(g))
    joint_weight = np.stack([1 - w, w, np.zeros_like(w), np.zeros_like(w)], axis=1)
    skin = (joint_index, joint_weight)
    gpu, image = gpu_prepare(gl_ctx, g, CAMERA, skin=skin, bones=bones)
    ref = twin.prepare(g, CAMERA, bones, joint_index, joint_weight)
    vis = ref["visible"]
    np.testing.assert_array_equal(gpu["visible"], vis)
    assert_close(gpu["center"][vis], ref["center"][vis])
    assert_close(gpu["radius"][vis], ref["radius"][vis])
    assert_close(gpu["color"][vis], ref["color"][vis])
    rest, rest_image = gpu_prepare(gl_ctx, g, CAMERA)
    moved = np.linalg.norm(gpu["center"][vis] - rest["center"][vis], axis=1)
    assert np.median(moved) > 5.0  # the pose visibly moved the splats
    assert np.abs(image - rest_image).max() > 0.2


def test_identity_bones_leave_the_image_unchanged(gl_ctx):
    g = random_gaussians(1000, seed=9, sh_coeffs=4)
    skin = (np.zeros((1000, 4), dtype=np.int32), np.tile([1.0, 0, 0, 0], (1000, 1)))
    _, skinned = gpu_prepare(gl_ctx, g, CAMERA, skin=skin, bones=np.eye(4)[None])
    _, plain = gpu_prepare(gl_ctx, g, CAMERA)
    assert np.abs(skinned - plain).max() < 2e-3


def test_render_images_many_cameras_share_one_upload(gl_ctx):
    g = random_gaussians(500, seed=2, sh_coeffs=1)
    cams = [CAMERA, CAMERA.resized(64, 48)]
    images = render_images(g, cams, ctx=gl_ctx)
    assert images[0].shape == (240, 320, 4) and images[1].shape == (48, 64, 4)
    assert images[0][..., 3].max() > 0.5


def test_gpu_prefix_scan_equals_numpy_exclusive_cumsum(gl_ctx):
    from drive_core.render.gpu_scan import GpuPrefixScan

    scan = GpuPrefixScan(gl_ctx)
    for n in (1, 255, 256, 257, 100_003):
        data = np.random.default_rng(n).integers(0, 1000, size=n).astype(np.uint32)
        buf = gl_ctx.buffer(data.tobytes())
        scan.scan(buf, n)
        out = np.frombuffer(buf.read(), dtype=np.uint32)
        np.testing.assert_array_equal(out, np.cumsum(data) - data)
        buf.release()
    scan.release()

"""The front-to-back chunked draw (pixels and splats behind opaque pixels skipped) against the
reference: the renderer's back-to-front single draw (`skip_opaque=False`, today's algorithm) and
the numpy twin; the level-of-detail budget; and (slow) its speed on a dense cloud."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.render import splat_renderer, twin
from drive_core.render.camera import Camera
from drive_core.render.offscreen import OffscreenTarget
from drive_core.render.splat_renderer import SplatRenderer, lod_ranks, lod_scale, lod_subset

pytestmark = pytest.mark.gl


def dense_cloud(n: int, seed: int = 0, max_opacity: float = 0.99) -> Gaussians:
    """A solid cylinder of small splats (radius 0.25, height 1.8), hundreds deep on each pixel."""
    rng = np.random.default_rng(seed)
    r = 0.25 * np.sqrt(rng.uniform(0, 1, n))
    theta = rng.uniform(0, 2 * np.pi, n)
    means = np.stack([r * np.cos(theta), rng.uniform(-0.9, 0.9, n), r * np.sin(theta)], axis=1)
    return Gaussians.from_activated(
        means, rng.uniform(0.004, 0.02, (n, 3)), rng.normal(size=(n, 4)),
        rng.uniform(0.05, max_opacity, n), sh=rng.normal(0, 0.3, (n, 4, 3)))


def view(width: int, height: int, yaw: float = 0.3) -> Camera:
    return Camera.looking_at((2.2 * math.sin(yaw), 0.2, 2.2 * math.cos(yaw)), (0, 0, 0), width, height,
                             fov_y=math.radians(60))


def render(ctx, g, camera, background=(0.0, 0.0, 0.0, 1.0), float_color=True, **options):
    """(image (H, W, 4), FrameTimings, fragments that passed the tests) of one frame."""
    renderer = SplatRenderer(ctx, sort="cpu", **options.pop("renderer", {}))
    target = OffscreenTarget(ctx, camera.width, camera.height, float_color=float_color)
    query = ctx.query(samples=True)
    try:
        renderer.set_gaussians(g)
        target.begin(background)
        with query:
            timings = renderer.render(camera, **options)
        return target.read(), timings, query.samples
    finally:
        target.release()
        renderer.release()


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(1.0 / mse)


def test_dense_cloud_still_image_matches_the_back_to_front_reference(gl_ctx):
    g = dense_cloud(60_000)
    cam = view(320, 240)
    fast, timings, fast_fragments = render(gl_ctx, g, cam)
    ref, ref_timings, ref_fragments = render(gl_ctx, g, cam, renderer={"skip_opaque": False})
    assert timings.chunks > 1 and ref_timings.chunks == 1  # the two paths really differ
    assert fast[..., 3].max() > 0.99 and (fast[..., 3] > 0.5).mean() > 0.05  # a solid object in view
    rgb_fast, rgb_ref = np.clip(fast[..., :3], 0, 1), np.clip(ref[..., :3], 0, 1)
    assert np.abs(rgb_fast - rgb_ref).max() <= 2.0 / 255.0
    assert psnr(rgb_fast, rgb_ref) >= 45.0
    assert np.abs(fast[..., 3] - ref[..., 3]).max() <= 2.0 / 255.0
    # the work saved: most fragments behind opaque pixels are never shaded
    assert fast_fragments < ref_fragments / 4


@pytest.mark.parametrize("background", [(0.0, 0.0, 0.0, 0.0), (0.2, 0.5, 0.9, 1.0)])
def test_chunked_image_is_composited_over_the_framebuffer_like_back_to_front_blending(gl_ctx, background):
    g = dense_cloud(30_000, seed=1)
    cam = view(160, 120, yaw=1.1)
    fast, timings, _ = render(gl_ctx, g, cam, background)
    ref, _, _ = render(gl_ctx, g, cam, background, renderer={"skip_opaque": False})
    assert timings.chunks > 1
    np.testing.assert_allclose(fast, ref, atol=2.0 / 255.0)
    corner = fast[0, 0]  # no splat there: the background as it was cleared
    np.testing.assert_allclose(corner, background, atol=1e-3)


def test_back_to_front_draw_in_parts_gives_the_one_draw_image(gl_ctx, monkeypatch):
    """The back-to-front draw issued as DRAW_PARTS draws (flushed in between) blends the same
    fragments in the same order as one draw: the same image, bit for bit."""
    g = dense_cloud(3001, seed=3)  # not a multiple of the parts
    cam = view(160, 120, yaw=0.7)
    parts, timings, _ = render(gl_ctx, g, cam, renderer={"skip_opaque": False})
    monkeypatch.setattr(splat_renderer, "DRAW_PARTS", 1)
    whole, _, _ = render(gl_ctx, g, cam, renderer={"skip_opaque": False})
    assert timings.chunks == 1 and splat_renderer.DRAW_PARTS == 1 and (whole[..., 3] > 0.5).mean() > 0.05
    np.testing.assert_array_equal(parts, whole)


def test_chunked_draw_matches_the_numpy_twin(gl_ctx, monkeypatch):
    """A small dense scene forced through the chunked path against twin.rasterize (float64
    back to front). Opacities stay below 0.35, where the quads' 3σ cut removes nothing above
    alpha 1/255, so the twin needs no cut."""
    monkeypatch.setattr(splat_renderer, "SPLATS_PER_CHUNK", 100)
    g = dense_cloud(5000, seed=2, max_opacity=0.35).replace(log_scales=np.full((5000, 3), np.log(0.04)))
    cam = view(64, 48)
    image, timings, _ = render(gl_ctx, g, cam, (0.0, 0.0, 0.0, 0.0))
    assert timings.chunks > 4
    ref = twin.rasterize(twin.prepare(g, cam), 64, 48)
    assert (image[..., 3] > 0.999).sum() > 100  # pixels do become opaque, so splats are skipped
    assert np.abs(np.clip(image[..., :3], 0, 1) - np.clip(ref, 0, 1)).max() <= 2.0 / 255.0


def test_renderer_leaves_the_callers_framebuffer_and_viewport_bound(gl_ctx):
    g = dense_cloud(30_000, seed=3)
    cam = view(96, 64)
    renderer = SplatRenderer(gl_ctx)
    target = OffscreenTarget(gl_ctx, 128, 96)
    try:
        renderer.set_gaussians(g)
        target.begin()
        gl_ctx.viewport = (0, 0, 96, 64)
        assert renderer.render(cam).chunks > 1
        assert gl_ctx.fbo == target.fbo and tuple(gl_ctx.viewport) == (0, 0, 96, 64)
        image = target.read()
        assert image[-64:, :96, 3].max() > 0.99  # drawn inside the viewport (bottom-left in GL)
        assert image[:32, :, :3].max() == 0.0 and image[:, 96:, :3].max() == 0.0
    finally:
        target.release()
        renderer.release()


def test_lod_budget_draws_a_fixed_uniform_subset_that_covers_the_figure(gl_ctx):
    g = dense_cloud(40_000, seed=4)
    cam = view(160, 120)
    full, full_t, _ = render(gl_ctx, g, cam, float_color=True)
    lod, lod_t, _ = render(gl_ctx, g, cam, budget=5_000)
    again, _, _ = render(gl_ctx, g, cam, budget=5_000)
    everything, all_t, _ = render(gl_ctx, g, cam, budget=10**9)
    assert full_t.visible == 40_000 and lod_t.visible == 5_000 and all_t.visible == 40_000
    np.testing.assert_array_equal(lod, again)  # the same subset every frame: no shimmer when still
    np.testing.assert_array_equal(everything, full)
    covered_full, covered_lod = full[..., 3] > 0.5, lod[..., 3] > 0.5
    assert (covered_full & covered_lod).sum() > 0.9 * covered_full.sum()  # no holes in the figure
    # uniform: every fifth of the cloud's height keeps about its share of the subset
    ranks = lod_ranks(40_000)
    kept = ranks < 5_000
    heights = np.digitize(g.means[:, 1], np.linspace(-0.9, 0.9, 6)[1:-1])
    shares = np.bincount(heights[kept], minlength=5) / kept.sum()
    np.testing.assert_allclose(shares, 0.2, atol=0.02)
    assert np.array_equal(np.sort(ranks), np.arange(40_000))  # a permutation: nested subsets
    with pytest.raises(DriveValueError):
        render(gl_ctx, g, cam, budget=0)


def test_lod_subset_is_the_set_a_budget_draws(gl_ctx):
    """One-off renders (the rigger's views) upload only lod_subset: the same splats, scaled as
    the budget scales them, so its full render is the budget's frame."""
    g = dense_cloud(20_000, seed=5)
    cam = view(96, 80)
    kept = lod_subset(g, 3_000)
    assert len(kept) == 3_000 and lod_subset(g, 20_000) is g
    np.testing.assert_array_equal(kept.means, g.means[np.sort(np.flatnonzero(lod_ranks(20_000) < 3_000))])
    np.testing.assert_allclose(kept.scales / g.scales[lod_ranks(20_000) < 3_000], lod_scale(20_000, 3_000), rtol=1e-5)
    budget, _, _ = render(gl_ctx, g, cam, budget=3_000)
    alone, _, _ = render(gl_ctx, kept, cam)
    assert budget[..., 3].max() > 0.5
    # the depth keys are quantised over each set's own bounds: ties may order differently
    assert psnr(alone, budget) > 45


@pytest.mark.slow
def test_chunked_draw_is_faster_on_a_dense_cloud(gl_ctx):
    """200k splats at 1280x720, the camera 3 away with a 90° field of view, the two paths
    alternated frame by frame: the chunked draw's median CPU time (the process's, rasteriser
    threads included, so other jobs on the machine matter less) under 1/1.8 of the
    back-to-front reference's."""
    g = dense_cloud(200_000, seed=5)
    renderers = [SplatRenderer(gl_ctx), SplatRenderer(gl_ctx, skip_opaque=False)]
    target = OffscreenTarget(gl_ctx, 1280, 720, float_color=False)
    times = [[], []]
    try:
        for r in renderers:
            r.set_gaussians(g)
        for frame in range(9):
            yaw = 0.7 * frame
            cam = Camera.looking_at((3 * math.sin(yaw), 0.0, 3 * math.cos(yaw)), (0, 0, 0), 1280, 720,
                                    fov_y=math.pi / 2)
            for r, out in zip(renderers, times):
                t0 = time.process_time()
                target.begin()
                r.render(cam)
                gl_ctx.finish()
                if frame:
                    out.append(time.process_time() - t0)
    finally:
        target.release()
        for r in renderers:
            r.release()
    assert np.median(times[1]) > 1.8 * np.median(times[0])

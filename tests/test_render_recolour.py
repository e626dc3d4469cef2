"""`SplatRenderer.set_colors`: new colours for the uploaded splats without a full re-upload."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.render.camera import Camera
from drive_core.render.offscreen import OffscreenTarget
from drive_core.render.splat_renderer import SplatRenderer
from drive_core.rotation import axis_angle_matrix

pytestmark = pytest.mark.gl

CAMERA = Camera.looking_at(eye=(0.3, 0.4, 4.0), target=(0.0, 0.0, 0.0), width=320, height=240, fov_y=math.radians(45))


def random_gaussians(n: int, seed: int, sh_coeffs: int = 16) -> Gaussians:
    rng = np.random.default_rng(seed)
    return Gaussians(means=rng.uniform(-1, 1, size=(n, 3)), log_scales=rng.uniform(-4.0, -1.5, size=(n, 3)),
                     quats=rng.normal(size=(n, 4)), opacity_logits=rng.normal(size=n) * 2,
                     sh=rng.normal(size=(n, sh_coeffs, 3)) * 0.4)


def draw(ctx, renderer: SplatRenderer) -> np.ndarray:
    target = OffscreenTarget(ctx, CAMERA.width, CAMERA.height)
    try:
        target.begin((0.0, 0.0, 0.0, 0.0))
        renderer.render(CAMERA)
        return target.read()
    finally:
        target.release()


def skin_and_pose(n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every splat on one of two bones, the second turned and shifted."""
    index = np.zeros((n, 4), dtype=np.int32)
    index[:, 0] = rng.integers(0, 2, size=n)
    weight = np.zeros((n, 4), dtype=np.float32)
    weight[:, 0] = 1.0
    bones = np.tile(np.eye(4), (2, 1, 1))
    bones[1, :3, :3] = axis_angle_matrix(np.array([0.0, 1.0, 0.0]), 0.6)
    bones[1, :3, 3] = (0.2, -0.1, 0.0)
    return index, weight, bones


@pytest.mark.parametrize("skinned", [False, True])
def test_colour_only_update_draws_what_a_full_upload_draws(gl_ctx, skinned):
    g = random_gaussians(4000, seed=1)
    recoloured = g.replace(sh=np.random.default_rng(2).normal(size=g.sh.shape) * 0.4)
    skin = skin_and_pose(len(g), np.random.default_rng(3)) if skinned else None
    updated, fresh = SplatRenderer(gl_ctx), SplatRenderer(gl_ctx)
    try:
        updated.set_gaussians(g)
        if skin is not None:
            updated.set_skin(*skin[:2])
            updated.set_bone_matrices(skin[2])
        before = draw(gl_ctx, updated)
        updated.set_colors(recoloured.sh)  # the skin binding and the pose stay
        after = draw(gl_ctx, updated)

        fresh.set_gaussians(recoloured)
        if skin is not None:
            fresh.set_skin(*skin[:2])
            fresh.set_bone_matrices(skin[2])
        expected = draw(gl_ctx, fresh)
    finally:
        updated.release()
        fresh.release()
    assert np.abs(before - expected).max() > 0.2  # the colours did change
    # equal but for a few pixels where splats at equal depth may blend in another order (seen on
    # one machine: 0.5% of the values, at most 0.013 apart)
    np.testing.assert_allclose(after, expected, atol=0.02)
    assert np.mean(after != expected) < 0.01


def test_colours_must_match_the_uploaded_set(gl_ctx):
    g = random_gaussians(100, seed=4, sh_coeffs=4)
    renderer = SplatRenderer(gl_ctx)
    try:
        with pytest.raises(DriveValueError):
            renderer.set_colors(g.sh)  # nothing uploaded yet
        renderer.set_gaussians(g)
        with pytest.raises(DriveValueError):
            renderer.set_colors(g.sh[:50])
        with pytest.raises(DriveValueError):
            renderer.set_colors(np.zeros((100, 1, 3)))
    finally:
        renderer.release()

"""app.picking: joints projected through a camera, nearest within a radius, front-most on ties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.picking import pick_joint, project_to_pixels
from drive_core.render.camera import Camera

W, H = 640, 480


@pytest.fixture
def camera() -> Camera:
    return Camera.looking_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), W, H, fov_y=math.radians(40.0))


def view_proj(cam: Camera) -> np.ndarray:
    return cam.projection() @ cam.view


def test_projection_matches_the_camera(camera):
    pts = np.random.default_rng(0).uniform(-1, 1, size=(50, 3))
    pix, depth = project_to_pixels(pts, view_proj(camera), (W, H))
    ref_pix, ref_depth = camera.project(pts)
    np.testing.assert_allclose(pix, ref_pix, atol=1e-6)
    np.testing.assert_allclose(depth, ref_depth, atol=1e-9)


def test_picks_the_nearest_projection_within_the_radius(camera):
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    pix, _ = camera.project(pts)
    vp = view_proj(camera)
    assert pick_joint(pix[1] + (3.0, -2.0), pts, vp, (W, H)) == 1
    assert pick_joint(pix[2], pts, vp, (W, H)) == 2
    # outside every joint's radius: nothing
    assert pick_joint(pix[0] + (11.0, 0.0), pts, vp, (W, H), radius_px=10) is None
    assert pick_joint(pix[0] + (11.0, 0.0), pts, vp, (W, H), radius_px=12) == 0


def test_front_most_wins_when_projections_coincide(camera):
    # two joints on the same ray through the camera: the nearer one (larger z) is in front
    eye, far = np.array([0.0, 0.0, 5.0]), np.array([0.2, 0.1, -1.0])
    pts = np.array([far, eye + (far - eye) * (4.0 / 6.0)])  # same ray, the second 2 units nearer
    pix, depth = camera.project(pts)
    assert np.linalg.norm(pix[0] - pix[1]) < 0.5 and depth[1] < depth[0]
    assert pick_joint(pix[0], pts, view_proj(camera), (W, H)) == 1
    assert pick_joint(pix[0], pts[::-1], view_proj(camera), (W, H)) == 0


def test_behind_the_camera_and_empty_are_never_picked(camera):
    pts = np.array([[0.0, 0.0, 6.0]])  # behind the eye at z=5
    assert pick_joint((W / 2, H / 2), pts, view_proj(camera), (W, H), radius_px=1e6) is None
    assert pick_joint((W / 2, H / 2), np.zeros((0, 3)), view_proj(camera), (W, H)) is None

import math

import numpy as np
import pytest

from drive_core.errors import DriveValueError
from drive_core.render.camera import Camera, OrbitController
from drive_core.render.views import canonical_cameras, framed_camera, parse_view


def test_canonical_views_frame_the_canonical_box():
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (0.0, 1.0) for z in (-0.5, 0.5)])
    cams = canonical_cameras(256, 256)
    assert list(cams) == ["front", "left", "back", "right"]
    for cam in cams.values():
        px, depth = cam.project(corners)
        assert (depth > 0).all()
        assert (px >= 0).all() and (px <= 256).all()
        height_px = px[:, 1].max() - px[:, 1].min()
        assert height_px > 0.6 * 256  # the character fills most of the view


def test_canonical_views_look_at_the_named_sides():
    cams = canonical_cameras()
    nose, left_hand = np.array([[0.0, 0.9, 0.1]]), np.array([[0.45, 0.7, 0.0]])
    assert cams["front"].position[2] > 1 and cams["back"].position[2] < -1
    assert cams["left"].position[0] > 1 and cams["right"].position[0] < -1
    # from the front the character's left hand (+X) is on the image's right
    assert cams["front"].project(left_hand)[0][0, 0] > 128
    # from the left, the hand is nearer than the nose
    assert cams["left"].project(left_hand)[1][0] < cams["left"].project(nose)[1][0]


def test_parse_view():
    assert parse_view("front") == 0 and parse_view("orbit:45") == 45 and parse_view("orbit:-10.5") == -10.5
    with pytest.raises(DriveValueError):
        parse_view("top")


def test_projection_matrix_agrees_with_pixel_projection():
    cam = Camera.looking_at((1.0, 2.0, 3.0), (0, 0.5, 0), 320, 200, math.radians(50))
    pts = np.random.default_rng(0).uniform(-1, 1, size=(20, 3))
    px, depth = cam.project(pts)
    h = np.c_[pts, np.ones(20)] @ (cam.projection() @ cam.view).T
    ndc = h[:, :2] / h[:, 3:]
    np.testing.assert_allclose((ndc[:, 0] + 1) * 160, px[:, 0], atol=1e-9)
    np.testing.assert_allclose((1 - ndc[:, 1]) * 100, px[:, 1], atol=1e-9)
    np.testing.assert_allclose(h[:, 3], depth)


def test_orbit_controller_orbits_pans_and_zooms():
    ctl = OrbitController(target=np.zeros(3), distance=4.0)
    np.testing.assert_allclose(ctl.eye(), [0, 0, 4])
    ctl.orbit(-math.pi / 2 / ctl.orbit_speed, 0)  # drag left by a quarter turn
    np.testing.assert_allclose(ctl.eye(), [4, 0, 0], atol=1e-9)
    ctl.orbit(0, 1e6)
    assert ctl.pitch == pytest.approx(math.radians(89))
    ctl.pitch = 0.0
    ctl.zoom(1)
    assert ctl.distance == pytest.approx(3.6)
    before = ctl.camera(200, 100).project(np.zeros((1, 3)))[0][0]
    ctl.pan(10, 0, viewport_height=100)
    after = ctl.camera(200, 100).project(np.zeros((1, 3)))[0][0]
    assert after[0] - before[0] == pytest.approx(10, abs=1e-6)  # the scene follows the cursor


def test_framed_camera_sees_the_whole_box():
    lo, hi = np.array([-3.0, 0, -1]), np.array([5.0, 2, 1])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    for yaw in (0, 90, 200):
        cam = framed_camera(lo, hi, yaw, 300, 150)
        px, depth = cam.project(corners)
        assert (depth > cam.near).all() and (px[:, 0] >= 0).all() and (px[:, 0] <= 300).all()
        assert (px[:, 1] >= 0).all() and (px[:, 1] <= 150).all()

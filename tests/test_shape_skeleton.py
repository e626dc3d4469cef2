"""The shape skeleton for characters that are not humanoid: on a hand-made star of tubes its
joints run along the tubes' axes from a root at the centre, and `drive rig --joints shape`
writes a rig skinned by distance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drive_core.cli import main
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io import save_gaussians
from drive_core.rig import read_rig
from drive_core.rigging.shape_skeleton import shape_skeleton

ARMS = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1], [0, 1, 0]])  # a star: four legs and a neck
LENGTH, RADIUS = 1.0, 0.06


def _star(seed: int = 0) -> np.ndarray:
    """(N, 3) points on the surfaces of five tubes of LENGTH and RADIUS from the origin along ARMS."""
    rng = np.random.default_rng(seed)
    out = []
    for axis in ARMS:
        side = np.cross(axis, [0.3, 0.5, 0.7])
        side /= np.linalg.norm(side)
        other = np.cross(axis, side)
        t = rng.uniform(0.0, LENGTH, 1500)
        a = rng.uniform(0, 2 * np.pi, 1500)
        out.append(t[:, None] * axis + RADIUS * (np.cos(a)[:, None] * side + np.sin(a)[:, None] * other))
    return np.concatenate(out)


def _arm_of(p: np.ndarray) -> tuple[int, float, float]:
    """(arm, distance along it, distance from its axis) of a point."""
    along = ARMS @ p
    arm = int(np.argmax(along))
    return arm, float(along[arm]), float(np.linalg.norm(p - along[arm] * ARMS[arm]))


def test_joints_run_along_each_tube_axis_from_the_centre():
    sk = shape_skeleton(_star())
    assert np.linalg.norm(sk.positions[0]) < 0.15 and sk.parents[0] == -1  # the root: the centre
    assert (sk.parents[1:] >= 0).all() and (sk.parents[1:] < np.arange(1, len(sk))).all()
    arms = {}
    for p in sk.positions[1:]:
        arm, t, off = _arm_of(p)
        assert off < RADIUS  # on the tube's axis (a ring's mean), not on its surface
        arms.setdefault(arm, []).append(t)
    assert sorted(arms) == [0, 1, 2, 3, 4]
    for ts in arms.values():  # a chain down each tube, joints about STEP * size apart, to its end
        assert len(ts) >= 6 and max(ts) > 0.85 * LENGTH
    for j in range(1, len(sk)):  # a bone never jumps between tubes (the joints at the centre aside)
        parent = sk.parents[j]
        if np.linalg.norm(sk.positions[parent]) > 0.15:
            assert _arm_of(sk.positions[j])[0] == _arm_of(sk.positions[parent])[0]


def test_the_same_points_in_another_frame_give_the_same_skeleton_moved():
    points = _star()
    turn = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    a, b = shape_skeleton(points), shape_skeleton(points @ turn.T + 5.0)
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_allclose(a.positions @ turn.T + 5.0, b.positions, atol=1e-4)


def test_too_few_or_bad_points_are_refused():
    for bad in (np.zeros((5, 3)), np.zeros((100, 3)), np.full((100, 3), np.nan)):
        with pytest.raises(DriveValueError):
            shape_skeleton(bad)


def test_drive_rig_joints_shape_writes_a_rig_skinned_by_distance(tmp_path, capsys):
    points = _star().astype(np.float32)
    n = len(points)
    g = Gaussians(means=points, log_scales=np.full((n, 3), np.log(0.01), np.float32),
                  quats=np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)),
                  opacity_logits=np.full(n, 2.0, np.float32), sh=np.full((n, 1, 3), 0.5, np.float32))
    save_gaussians(tmp_path / "star.ply", g)
    assert main(["rig", str(tmp_path / "star.ply"), "--joints", "shape", "-o", str(tmp_path / "star.rig.json")]) == 0
    assert json.loads(capsys.readouterr().out)["groups"]["hair"] == 0
    rig = read_rig(tmp_path / "star.rig.json")
    assert len(rig.skin.points) == n
    np.testing.assert_allclose(rig.skin.joint_weight.sum(1), 1.0, atol=1e-5)
    # a point's heaviest joint lies on its own tube (or where the tubes meet)
    heaviest = rig.skin.joint_index[np.arange(n), rig.skin.joint_weight.argmax(1)]
    own = np.array([_arm_of(p)[0] for p in points[::97]])
    centre = np.linalg.norm(rig.skeleton.positions, axis=1) < 0.15  # the joints where the tubes meet
    joint_arm = np.array([-1 if centre[j] else _arm_of(rig.skeleton.positions[j])[0] for j in heaviest[::97]])
    assert ((joint_arm == own) | (joint_arm == -1)).mean() > 0.95
    assert main(["rig", str(tmp_path / "star.ply"), "--joints", "shape", "--density", "0.5"]) == 2

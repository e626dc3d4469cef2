"""The project's own motions (drive_core/animation/procedural.py) and the BVH files it ships."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from drive_core.animation import procedural
from drive_core.workflows import motion_assets
from drive_core.errors import DriveValueError
from drive_core.io.bvh import read_bvh
from drive_core.resources import asset_path
from drive_core.rotation import quat_to_matrix
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS

NAMES = tuple(procedural.MOTIONS)
FEET = ("J_Bip_L_Foot", "J_Bip_L_ToeBase", "J_Bip_R_Foot", "J_Bip_R_ToeBase")


@pytest.fixture(scope="module")
def clips():
    """File stem -> Motion read back from assets/motions."""
    return {name: read_bvh(asset_path("motions", f"{name}.bvh")) for name in NAMES}


def positions(motion, *joints: str) -> np.ndarray:
    """(T, len(joints), 3) world positions of the named joints."""
    pos = motion.global_positions().astype(np.float64)
    return pos[:, [motion.joint_names.index(j) for j in joints]]


@pytest.mark.parametrize("name", NAMES)
def test_clip_reads_back_with_the_body_joints_fps_and_duration(clips, name):
    motion = clips[name]
    assert sorted(motion.joint_names) == sorted(BODY_JOINTS)
    for j, joint in enumerate(motion.joint_names):  # the same tree, in the file's depth-first order
        parent = BODY_PARENTS[BODY_JOINTS.index(joint)]
        assert (motion.joint_names[motion.parents[j]] if j else None) == (BODY_JOINTS[parent] if parent >= 0 else None)
    assert motion.fps == 30.0 and motion.source_scale == 0.01  # units detected as centimetres
    seconds = inspect.signature(procedural.MOTIONS[name]).parameters["seconds"].default
    assert (motion.frame_count - 1) / motion.fps == pytest.approx(seconds)
    made = procedural.MOTIONS[name]()
    assert made.frame_count == motion.frame_count
    order = [made.joint_names.index(j) for j in motion.joint_names]
    np.testing.assert_allclose(motion.global_positions(), made.global_positions()[:, order], atol=1e-5)


@pytest.mark.parametrize("name", ["walk", "idle", "wave"])
def test_feet_stay_at_or_above_the_ground(clips, name):
    assert positions(clips[name], *FEET)[..., 1].min() >= -0.01


def test_walk_moves_forward_at_a_walking_speed_and_loops(clips):
    walk = clips["walk"]
    travel = walk.root_translation[-1] - walk.root_translation[0]
    speed = travel[2] / ((walk.frame_count - 1) / walk.fps)
    assert 0.8 <= speed <= 1.8
    assert np.all(np.diff(walk.root_translation[:, 2]) > 0)
    assert np.abs(travel[:2]).max() < 1e-5  # back to the same height and side offset
    same = np.abs(np.sum(walk.rotations[0].astype(np.float64) * walk.rotations[-1], axis=-1))
    np.testing.assert_allclose(same, 1.0, atol=1e-6)  # q and -q are the same rotation
    # in every frame some foot joint is at its standing height (heel or toe on the ground)
    skeleton = procedural.reference_skeleton()
    standing = skeleton.positions[[skeleton.index(j) for j in FEET], 1]
    lowest = (positions(walk, *FEET)[..., 1] - standing).min(axis=1)
    assert lowest.min() > -1e-4 and lowest.max() < procedural.SOFT_CONTACT_M * np.log(4) + 1e-4


def test_walk_thighs_swing_in_opposite_phase(clips):
    walk = clips["walk"]
    hips = positions(walk, "J_Bip_L_UpperLeg", "J_Bip_R_UpperLeg")
    knees = positions(walk, "J_Bip_L_LowerLeg", "J_Bip_R_LowerLeg")
    forward = knees[..., 2] - hips[..., 2]  # (T, 2) knee ahead of its hip
    assert np.ptp(forward, axis=0).min() > 0.15
    assert np.corrcoef(forward.T)[0, 1] < -0.95


def test_walk_arms_hang_at_the_sides_and_counter_swing(clips):
    walk = clips["walk"]
    shoulder, hand = positions(walk, "J_Bip_L_UpperArm"), positions(walk, "J_Bip_L_Hand")
    arm = hand[:, 0] - shoulder[:, 0]
    below = np.degrees(np.arcsin(-arm[:, 1] / np.linalg.norm(arm, axis=1)))
    assert 55 < below.mean() < 85  # about 72° down from the T-pose (the elbow bends a little)
    left_knee = positions(walk, "J_Bip_L_LowerLeg")[:, 0, 2] - positions(walk, "J_Bip_L_UpperLeg")[:, 0, 2]
    assert np.corrcoef(left_knee, arm[:, 2])[0, 1] < -0.9  # the left arm swings back as the left leg goes forward


def test_wave_raises_one_hand_above_the_head(clips):
    wave = clips["wave"]
    hands = positions(wave, "J_Bip_L_Hand", "J_Bip_R_Hand")[..., 1]
    top = positions(wave, "J_Bip_C_HeadTop_End")[:, 0, 1]
    above = hands > top[:, None]
    assert above[:, 1].sum() > wave.frame_count // 3 and not above[:, 0].any()
    np.testing.assert_allclose(wave.rotations[0], wave.rotations[-1], atol=1e-6)


def test_jump_lifts_both_feet_off_the_ground_mid_clip(clips):
    jump = clips["jump"]
    feet = positions(jump, *FEET)[..., 1]
    rest = feet[0]
    mid = jump.frame_count // 2
    assert (feet[mid] - rest).min() > 0.15
    assert np.abs(feet[[0, -1]] - rest).max() < 1e-4  # starts and ends standing
    assert feet.min() >= rest.min() - 1e-3


def test_spin_turns_the_root_once_about_up(clips):
    spin = clips["spin"]
    facing = quat_to_matrix(spin.rotations[:, 0].astype(np.float64))[:, :, 2]  # where the root's +Z points
    assert np.abs(facing[:, 1]).max() < 1e-6  # the turn is about +Y only
    heading = np.unwrap(np.arctan2(facing[:, 0], facing[:, 2]))
    assert np.degrees(heading[-1] - heading[0]) == pytest.approx(360.0, abs=1.0)
    assert np.all(np.diff(heading) > -1e-4)  # to the left (counter-clockwise seen from above)


def test_regenerated_files_are_byte_identical(tmp_path):
    written = motion_assets.write_motion_assets(tmp_path / "motions")
    assert [p.name for p in written] == [f"{name}.bvh" for name in NAMES]
    for path in written:
        assert path.read_bytes() == asset_path("motions", path.name).read_bytes(), path.name


def test_clip_lengths_follow_fps_and_seconds():
    walk = procedural.walk_cycle(fps=20, seconds=2.2)  # two cycles
    assert walk.frame_count == 45 and walk.fps == 20
    np.testing.assert_allclose(walk.rotations[0], walk.rotations[-1], atol=1e-7)
    half = walk.frame_count // 2
    np.testing.assert_allclose(walk.rotations[0], walk.rotations[half], atol=1e-6)
    with pytest.raises(DriveValueError):
        procedural.spin(fps=30, seconds=0.01)

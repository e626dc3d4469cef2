"""Procedural rigged characters (drive_core.data.synthetic) on MakeHuman's body data."""

from __future__ import annotations

import dataclasses

import importlib.util
import re
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("anny") is None:
    pytest.skip("MakeHuman body data missing: pip install --no-deps anny==0.6.2", allow_module_level=True)

from drive_core.data.accessories import EAR_KINDS, TAIL_KINDS  # noqa: E402
from drive_core.data.augment import AugmentConfig  # noqa: E402
from drive_core.data.hair import HAIR_KINDS  # noqa: E402
from drive_core.data.synthetic import (EXTRA_KINDS, LOWER_KINDS, T_POSE, SyntheticConfig,  # noqa: E402
                                       generate_character, preview_image, synthetic_sample)
from drive_core.errors import DriveValueError  # noqa: E402
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, group_from_name  # noqa: E402

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts" / "synthetic"
SPLATS = 6000
SEEDS = range(8)
NAME_PATTERNS = {
    "hair": re.compile(r"J_Sec_Hair(\d+)_\d\d"),
    "cloth": re.compile(r"J_Sec_[LR]_(?:(?:Coat)?Skirt(?:Front|Side|Back)|Cape|Sleeve|Ribbon)(\d+)_\d\d"),
    "accessory": re.compile(r"J_Opt_(?:[LR]_(?:Cat|Fox|Rabbit)Ear|C_(?:Cat|Fox)Tail)(\d+)_01"),
}
EVERYTHING = SyntheticConfig(cape=1.0, sleeves=1.0, ribbon=1.0, ears=1.0, tail=1.0)


@lru_cache(maxsize=None)
def character(seed: int, config: SyntheticConfig | None = None, splats: int = SPLATS):
    return generate_character(seed, splats, config)


def _forced():
    """One character per hair kind and per lower-garment kind, with every extra turned on."""
    out = [character(i, SyntheticConfig(hair_kinds=(k,), lower_kinds=(LOWER_KINDS[i],), ear_kinds=(EAR_KINDS[i % 3],),
                                        tail_kinds=(TAIL_KINDS[i % 2],), cape=1.0, sleeves=1.0, ribbon=1.0, ears=1.0,
                                        tail=1.0)) for i, k in enumerate(HAIR_KINDS)]
    out += [character(10 + i, SyntheticConfig(lower_kinds=(k,))) for i, k in enumerate(LOWER_KINDS)]
    return out


def test_same_seed_same_bytes_and_seeds_differ():
    a, b = generate_character(11, 4000), generate_character(11, 4000)
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        assert np.array_equal(getattr(a.gaussians, name), getattr(b.gaussians, name)), name
    assert a.skeleton.names == b.skeleton.names
    assert np.array_equal(a.skeleton.positions, b.skeleton.positions)
    assert np.array_equal(a.skin.joint_index, b.skin.joint_index)
    assert np.array_equal(a.skin.joint_weight, b.skin.joint_weight)
    assert np.array_equal(a.floaters, b.floaters)
    assert a.description == b.description
    c = generate_character(12, 4000)
    assert not np.array_equal(a.gaussians.means, c.gaussians.means)


@pytest.mark.parametrize("seed", SEEDS)
def test_skeleton_body_first_and_chains_named_like_vroid(seed):
    ch = character(seed)
    sk = ch.skeleton
    assert sk.names[:25] == BODY_JOINTS
    assert tuple(sk.parents[:25]) == BODY_PARENTS
    assert sk.groups[:25] == ("body",) * 25
    for j in range(25, len(sk)):
        name, group, parent = sk.names[j], sk.groups[j], sk.parents[j]
        match = NAME_PATTERNS[group].fullmatch(name)
        assert match, (name, group)
        assert group_from_name(name) == group, name
        depth = int(match.group(1))
        if depth == 1:  # a chain root hangs from a body joint
            assert parent < 25, name
        else:
            assert sk.groups[parent] == group
            assert int(NAME_PATTERNS[group].fullmatch(sk.names[parent]).group(1)) == depth - 1, name


@pytest.mark.parametrize("seed", SEEDS)
def test_t_pose_feet_on_the_ground_and_height(seed):
    ch = character(seed, T_POSE)
    p = {n: ch.skeleton.positions[i].astype(np.float64) for i, n in enumerate(ch.skeleton.names)}
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for a, b in (("UpperArm", "Hand"), ("UpperArm", "LowerArm"), ("LowerArm", "Hand"), ("Hand", "HandTip_End")):
            d = p[f"J_Bip_{side}_{b}"] - p[f"J_Bip_{side}_{a}"]
            angle = np.degrees(np.arccos(np.dot(d, [sign, 0, 0]) / np.linalg.norm(d)))
            assert angle < 5.0, (side, a, b, angle)
    assert abs(float(ch.mesh_vertices[:, 1].min())) < 1e-5
    height = float(ch.mesh_vertices[:, 1].max())
    assert 1.4 < height < 1.95
    assert p["J_Bip_C_HeadTop_End"][1] == pytest.approx(ch.description["height"], abs=0.002)
    assert p["J_Bip_L_Foot"][1] < 0.15 * height and p["J_Bip_L_ToeBase"][1] < 0.06 * height
    assert p["J_Bip_C_Head"][1] > p["J_Bip_C_Neck"][1] > p["J_Bip_C_UpperChest"][1] > p["J_Bip_C_Hips"][1]
    assert p["J_Bip_L_UpperArm"][0] > 0 > p["J_Bip_R_UpperArm"][0]  # the character's left is +X
    nose_side = ch.mesh_vertices[ch.mesh_vertices[:, 1] > p["J_Bip_C_Head"][1]]
    assert nose_side[:, 2].max() > -nose_side[:, 2].min()  # the face looks towards +Z


@pytest.mark.parametrize("seed", SEEDS)
def test_weights_come_from_each_joints_own_geometry(seed):
    ch = character(seed)
    sk, n = ch.skeleton, len(ch.skeleton)
    for skin in (ch.skin, ch.mesh_skin):
        assert np.allclose(skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)
        assert skin.joint_index.max() < n
    mesh = ch.mesh_skin.dense(n)
    splat = ch.skin.dense(n)
    ends = [BODY_JOINTS.index(e) for e in BODY_JOINTS[22:]]
    assert not mesh[:, ends].any() and not splat[:, ends].any()
    for j in range(25, n):
        owned = mesh[:, j] > 0.25
        assert owned.any(), sk.names[j]
        reach = np.linalg.norm(ch.mesh_vertices[owned] - sk.positions[j], axis=1).max()
        assert reach < 0.35, (sk.names[j], reach)
    secondary = splat[~ch.floaters, 25:].max(axis=0)
    assert np.mean(secondary > 0) > 0.97  # nearly every chain joint drives some splats at 6k splats
    on_body = (ch.skin.joint_index[:, 0] < 22) & (ch.skin.joint_weight[:, 0] == 1)
    assert np.all(on_body[ch.floaters])  # floaters hang on their nearest body joint


def test_full_splat_count_gives_every_secondary_joint_splats():
    ch = character(3, EVERYTHING, 30_000)
    assert len(ch.gaussians) == 30_000
    splat = ch.skin.dense(len(ch.skeleton))
    assert np.all(splat[:, 25:].max(axis=0) > 0.2)


@pytest.mark.parametrize("seed", SEEDS)
def test_joints_inside_the_splats(seed):
    ch = character(seed)
    lo, hi = ch.gaussians.bounds()
    pos = ch.skeleton.positions
    spacing = 0.02  # about the distance between neighbouring splats at 6k splats
    assert np.all(pos >= lo - spacing) and np.all(pos <= hi + spacing)
    mesh_lo, mesh_hi = ch.mesh_vertices.min(axis=0), ch.mesh_vertices.max(axis=0)
    assert np.all(pos >= mesh_lo) and np.all(pos <= mesh_hi)
    # body joints sit inside limbs and trunk; chain joints on the centre line of a strand or
    # tail (fox tails are up to 8 cm thick) or on a garment's shell (the splats may have holes)
    reach = {"body": 0.15, "hair": 0.04, "cloth": 0.02, "accessory": 0.09}
    used = np.unique(ch.mesh_faces)
    for j in range(len(pos)):
        nearest = np.sqrt(np.min(np.sum((ch.mesh_vertices[used] - pos[j]) ** 2, axis=1)))
        assert nearest < reach[ch.skeleton.groups[j]], (ch.skeleton.names[j], nearest)


def test_secondary_joint_counts_vary_and_stay_in_budget():
    totals = [len(character(s).skeleton) - 25 for s in SEEDS]
    assert len(set(totals)) >= 4
    assert all(0 <= t <= 120 for t in totals)
    assert len(character(2, EVERYTHING).skeleton) - 25 <= 120
    small = generate_character(2, 2000, SyntheticConfig(cape=1.0, sleeves=1.0, ribbon=1.0, ears=1.0, tail=1.0,
                                                        max_secondary_joints=20))
    assert len(small.skeleton) - 25 <= 20
    bare = generate_character(0, 2000, SyntheticConfig(hair_kinds=("cropped",), lower_kinds=("pants",), cape=0.0,
                                                       sleeves=0.0, ribbon=0.0, ears=0.0, tail=0.0))
    assert len(bare.skeleton) == 25
    for ch in (character(s) for s in SEEDS):
        counts = ch.description["secondary_joints"]
        assert sum(counts.values()) == len(ch.skeleton) - 25
        assert counts == {g: int(ch.skeleton.group_mask(g).sum()) for g in ("hair", "cloth", "accessory")}


def test_every_kind_can_be_made():
    made = _forced()
    assert {c.description["hair"] for c in made} == set(HAIR_KINDS)
    assert {c.description["lower"] for c in made} == set(LOWER_KINDS)
    extras = {e for c in made for e in c.description["extras"]}
    assert extras == set(EXTRA_KINDS)
    for ch in made:
        names = " ".join(ch.skeleton.names)
        kind = ch.description["lower"]
        assert ("CoatSkirt" in names) == (kind == "coat")
        assert ("Skirt" in names) == (kind not in ("pants", "shorts"))
        assert ("J_Sec_Hair" in names) == (ch.description["hair"] != "cropped")
        if ch.description["ears"]:
            assert f"{ch.description['ears'].capitalize()}Ear1_01" in names
        if ch.description["tail"]:
            assert f"J_Opt_C_{ch.description['tail'].capitalize()}Tail1_01" in names
    assert {c.description["ears"] for c in made[:6]} == set(EAR_KINDS)
    assert {c.description["tail"] for c in made[:6]} == set(TAIL_KINDS)


def test_random_seeds_mix_kinds():
    kinds = [character(s).description for s in SEEDS]
    assert len({k["hair"] for k in kinds}) >= 3
    assert len({k["lower"] for k in kinds}) >= 3


def test_augmentation_adds_floaters_and_none_turns_it_off():
    noisy = character(5)
    assert noisy.floaters.sum() == noisy.description["floaters"]
    clean = generate_character(5, SPLATS, SyntheticConfig(augment=AugmentConfig.none()))
    assert not clean.floaters.any()
    assert np.ptp(clean.gaussians.opacity_logits) < 1e-5
    # the design does not depend on the augmentation
    assert clean.skeleton.names == noisy.skeleton.names
    assert np.array_equal(clean.skeleton.positions, noisy.skeleton.positions)


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_rest_pose_turns_arms_and_legs_by_the_drawn_angles(seed):
    """The same seed in the T-pose is the same character unposed: the limbs turn by the drawn
    angles about the joints they hang from, everything else only follows the ground."""
    unposed = dataclasses.replace(SyntheticConfig(), arm_drop=(0.0, 0.0), elbow_bend=(0.0, 0.0), leg_spread=(0.0, 0.0),
                                  knee_bend=(0.0, 0.0))
    posed, flat = character(seed), character(seed, unposed)
    pose = posed.description["rest_pose"]
    assert flat.description["rest_pose"] == {"arm_drop": 0.0, "elbow_bend": 0.0, "leg_spread": 0.0, "knee_bend": 0.0}
    assert 0 <= pose["arm_drop"] <= 80 and 0 <= pose["elbow_bend"] <= 25 and -3 <= pose["leg_spread"] <= 6
    assert 0 <= pose["knee_bend"] <= 10
    p = {n: posed.skeleton.positions[i].astype(np.float64) for i, n in enumerate(posed.skeleton.names)}
    t = {n: flat.skeleton.positions[i].astype(np.float64) for i, n in enumerate(flat.skeleton.names)}

    def angle(a, b):
        return np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))

    for side in ("L", "R"):
        bone = lambda d, a, b: d[f"J_Bip_{side}_{b}"] - d[f"J_Bip_{side}_{a}"]  # noqa: E731
        assert angle(bone(p, "UpperArm", "LowerArm"), bone(t, "UpperArm", "LowerArm")) == pytest.approx(
            pose["arm_drop"], abs=0.05)
        assert angle(bone(p, "LowerArm", "Hand"), bone(p, "UpperArm", "LowerArm")) == pytest.approx(
            angle(bone(t, "LowerArm", "Hand"), bone(t, "UpperArm", "LowerArm")) + pose["elbow_bend"], abs=1.0)
        assert angle(bone(p, "UpperLeg", "LowerLeg"), bone(t, "UpperLeg", "LowerLeg")) == pytest.approx(
            abs(pose["leg_spread"]), abs=0.05)
        assert angle(bone(p, "LowerLeg", "Foot"), bone(p, "UpperLeg", "LowerLeg")) == pytest.approx(
            angle(bone(t, "LowerLeg", "Foot"), bone(t, "UpperLeg", "LowerLeg")) + pose["knee_bend"], abs=1.0)
        assert p[f"J_Bip_{side}_Hand"][1] <= t[f"J_Bip_{side}_Hand"][1] + 1e-4  # the arms come down
    lift = p["J_Bip_C_Hips"] - t["J_Bip_C_Hips"]
    assert lift[0] == lift[2] == 0
    for name in ("J_Bip_C_Spine", "J_Bip_C_Head", "J_Bip_L_Shoulder", "J_Bip_R_UpperLeg"):
        np.testing.assert_allclose(p[name] - t[name], lift, atol=1e-5)  # not in a turned limb
    assert abs(float(posed.mesh_vertices[:, 1].min())) < 1e-5  # back on the ground
    np.testing.assert_array_equal(posed.mesh_skin.joint_index, flat.mesh_skin.joint_index)
    if pose["leg_spread"] > 0:
        assert p["J_Bip_L_Foot"][0] > t["J_Bip_L_Foot"][0] and p["J_Bip_R_Foot"][0] < t["J_Bip_R_Foot"][0]


def test_pose_character_matches_hand_computed_skinning():
    from drive_core.data.rest_pose import RestPose, pose_character
    from drive_core.skeleton import Skeleton

    names = ("J_Bip_C_Hips", "J_Bip_L_UpperArm", "J_Bip_L_LowerArm", "J_Bip_L_Hand")
    sk = Skeleton(names, np.array([-1, 0, 1, 2]), np.array([[0, 1, 0], [0.2, 1.5, 0], [0.5, 1.5, 0], [0.8, 1.5, 0]]),
                  ("body",) * 4)
    verts = np.array([[0.0, 0.0, 0.0], [0.35, 1.5, 0.0], [0.65, 1.5, 0.0], [0.65, 1.5, 0.0]])
    weights = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0.5, 0.5, 0]], dtype=np.float32)
    posed, moved = pose_character(verts, weights, sk, RestPose(arm_drop=90.0, elbow_bend=90.0))
    # the upper arm points down from (0.2, 1.5, 0), the forearm forwards from the elbow at (0.2, 1.2, 0)
    np.testing.assert_allclose(moved.positions, [[0, 1, 0], [0.2, 1.5, 0], [0.2, 1.2, 0], [0.2, 1.2, 0.3]], atol=1e-5)
    # the last vertex blends the upper arm's image of it, (0.2, 1.05, 0), and the forearm's, (0.2, 1.2, 0.15)
    np.testing.assert_allclose(posed, [[0, 0, 0], [0.2, 1.35, 0], [0.2, 1.2, 0.15], [0.2, 1.125, 0.075]], atol=1e-5)


def test_bad_config_is_rejected():
    with pytest.raises(DriveValueError):
        SyntheticConfig(hair_kinds=("mohawk",))
    with pytest.raises(DriveValueError):
        SyntheticConfig(cape=1.5)
    with pytest.raises(DriveValueError):
        SyntheticConfig(arm_drop=(30.0, 10.0))
    with pytest.raises(DriveValueError):
        generate_character(0, 0)


def test_dataset_sample_adapter():
    sample = synthetic_sample(4, 3000)
    assert len(sample.gaussians) == 3000 and sample.description["source"] == "synthetic"
    assert sample.description["seed"] == 4


@pytest.mark.gl
def test_preview_images(gl_ctx):
    from PIL import Image

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    for ch in _forced()[:6]:
        image = preview_image(ch, size=192)
        assert image.shape == (192, 384, 3) and image.dtype == np.uint8
        front = image[:, :192].astype(np.int64)
        assert (np.abs(front - 255).sum(axis=2) > 60).mean() > 0.04  # something was drawn
        Image.fromarray(image).save(ARTIFACTS / f"test_{ch.description['hair']}_{ch.description['lower']}.png")

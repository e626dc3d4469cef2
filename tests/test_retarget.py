"""Retargeting: name tables and detection, fuzzy matching, bone directions, root motion."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from drive_core.animation.bvh_names import TABLES, bare_name
from drive_core.motion import Motion
from drive_core.pose import skeleton_motion
from drive_core.animation.retarget import FUZZY, match_names, retarget
from drive_core.errors import DriveValueError
from drive_core.io.bvh import BVHWarning, read_bvh
from drive_core.rotation import normalize_quats
from drive_core.skeleton import (BODY_JOINTS, BODY_PARENTS, CORE_BODY_JOINTS, MAKEHUMAN_GAME_ENGINE, MIXAMO,
                                 VRM_HUMANOID, Skeleton)

BVH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
REAL_FILES = sorted(BVH_DIR.glob("*.bvh")) if BVH_DIR.is_dir() else []
real_file = pytest.mark.parametrize(
    "path", REAL_FILES or [pytest.param(None, marks=pytest.mark.skip(reason=f"{BVH_DIR} is absent"))],
    ids=lambda p: p.stem if p else "absent")

#: File name prefix -> the convention its names follow (checked by hand against the hierarchies).
CONVENTION = {
    "aframevrm_": "biovision", "assimp_Boxing": "biovision", "bvhpython_test_mocapbank": "biovision",
    "assimp_cmu_": "cmu_mb", "dme_example_cmu": "cmu_mb", "xia_": "cmu_mb",
    "cmu_131_": "cmu_3dsmax", "bandai": "bandai", "bvhpython_test_freebvh_mixamo": "mixamo", "pymo_": "mixamo",
}
#: Convention -> source names of the upper arm, forearm, hand, thigh, shin and ankle, written here
#: independently of the name tables ({Side}: Left/Right, {S}: L/R).
LIMB_NAMES = {
    "biovision": ("{Side}Shoulder", "{Side}Elbow", "{Side}Wrist", "{Side}Hip", "{Side}Knee", "{Side}Ankle"),
    "cmu_3dsmax": ("{Side}Shoulder", "{Side}Elbow", "{Side}Wrist", "{Side}Hip", "{Side}Knee", "{Side}Ankle"),
    "cmu_mb": ("{Side}Arm", "{Side}ForeArm", "{Side}Hand", "{Side}UpLeg", "{Side}Leg", "{Side}Foot"),
    "mixamo": ("{Side}Arm", "{Side}ForeArm", "{Side}Hand", "{Side}UpLeg", "{Side}Leg", "{Side}Foot"),
    "bandai": ("UpperArm_{S}", "LowerArm_{S}", "Hand_{S}", "UpperLeg_{S}", "LowerLeg_{S}", "Foot_{S}"),
}
LIMB_JOINTS = ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")
#: (bone name, index of its start and end in LIMB_JOINTS)
BONES = (("upper arm", 0, 1), ("forearm", 1, 2), ("thigh", 3, 4), ("shin", 4, 5))


def tpose(height: float = 1.6, names=BODY_JOINTS) -> Skeleton:
    """A VRoid body skeleton (BODY_JOINTS order) in a T-pose, `height` tall, feet on y = 0, facing +Z."""
    at = {"C_Hips": (0, .90, 0), "C_Spine": (0, .98, 0), "C_Chest": (0, 1.10, 0), "C_UpperChest": (0, 1.22, 0),
          "C_Neck": (0, 1.36, 0), "C_Head": (0, 1.44, 0), "C_HeadTop_End": (0, 1.60, 0)}
    for sign, side in ((1, "L"), (-1, "R")):
        for part, (x, y, z) in {"Shoulder": (.02, 1.32, 0), "UpperArm": (.16, 1.32, 0), "LowerArm": (.44, 1.32, 0),
                                "Hand": (.68, 1.32, 0), "HandTip_End": (.86, 1.32, 0), "UpperLeg": (.09, .86, 0),
                                "LowerLeg": (.09, .48, .01), "Foot": (.09, .08, 0), "ToeBase": (.09, .02, .12)}.items():
            at[f"{side}_{part}"] = (sign * x, y, z)
    positions = np.array([at[n[len("J_Bip_"):]] for n in BODY_JOINTS]) * (height / 1.6)
    return Skeleton(tuple(names), np.array(BODY_PARENTS), positions, ("body",) * len(BODY_JOINTS))


def random_motion(skeleton: Skeleton, frames: int, seed: int, moving: np.ndarray | None = None) -> Motion:
    """A Motion over `skeleton`: frame 0 at rest, then random local rotations (up to ~70 degrees)
    on the joints where `moving` (J,) is set (default all), the root raised 0.3-0.5 m above rest
    and moved up to 0.5 m sideways, so the rest frame is the clip's lowest."""
    rng = np.random.default_rng(seed)
    count = len(skeleton)
    rotations = np.concatenate([np.ones((frames, count, 1)), rng.normal(0.0, 0.35, (frames, count, 3))], axis=-1)
    rotations[0] = (1, 0, 0, 0)
    if moving is not None:
        rotations[:, ~moving] = (1, 0, 0, 0)
    root = np.repeat(skeleton.positions[:1].astype(np.float64), frames, axis=0)
    root[1:] += rng.uniform((-.5, .3, -.5), (.5, .5, .5), (frames - 1, 3))
    return skeleton_motion(skeleton, normalize_quats(rotations), root, fps=30)


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees between the vectors a, b (..., 3), in float64."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def rename(motion: Motion, names) -> Motion:
    return Motion(tuple(names), motion.parents, motion.offsets, motion.rotations, motion.root_translation, motion.fps)


def read_clip(path: Path, max_frames: int = 120) -> Motion:
    """The file's clip, every k-th frame so that it has at most about `max_frames` frames."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BVHWarning)  # Boxing_Toes has one row too many
        motion = read_bvh(path)
    step = max(1, -(-motion.frame_count // max_frames))
    return motion.resampled(motion.fps / step)


def expected_convention(path: Path) -> str:
    return next(conv for prefix, conv in CONVENTION.items() if path.name.startswith(prefix))


@pytest.fixture(scope="module")
def character_skeleton() -> Skeleton:
    from drive_core.data.synthetic import generate_character

    return generate_character(seed=1, n_splats=2000).skeleton


# --- names ----------------------------------------------------------------------------------------


def test_bare_name_drops_namespaces():
    assert [bare_name(n) for n in ("mixamorig:LeftArm", "mixamorig1:LeftArm", "mixamorig12_LeftArm",
                                   "Armature|Hips", "Character1:Hips", "lowerback")] == \
        ["leftarm", "leftarm", "leftarm", "hips", "hips", "lowerback"]


@pytest.mark.parametrize("convention, names", [
    ("vroid", {n: n for n in BODY_JOINTS}),
    ("vrm", VRM_HUMANOID),
    ("mixamo", {v: "mixamorig1:" + m for v, m in MIXAMO.items()}),
    ("makehuman", MAKEHUMAN_GAME_ENGINE),
])
def test_detection_of_rig_conventions(convention, names):
    skeleton = tpose()
    source = rename(random_motion(skeleton, 2, seed=0), [names.get(n, n + "_x") for n in BODY_JOINTS])
    match = match_names(source)
    assert match.convention == convention
    assert match.missing == ()
    assert all(match.mapping[v] == names[v] for v in CORE_BODY_JOINTS)


@real_file
def test_detection_of_real_files(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BVHWarning)
        source = read_bvh(path)
    match = match_names(source)
    convention = expected_convention(path)
    assert match.convention == convention
    side = {"{Side}": "Left", "{S}": "L"}
    for part, pattern in zip(LIMB_JOINTS, LIMB_NAMES[convention]):
        name = match.mapping[f"J_Bip_L_{part}"]
        assert name.split(":")[-1] == pattern.replace("{Side}", side["{Side}"]).replace("{S}", side["{S}"])
    expected_missing = {"bandai": ("J_Bip_C_UpperChest",), "cmu_3dsmax": (), "cmu_mb": ()}
    if convention in expected_missing:
        assert match.missing == expected_missing[convention]
    # the fuzzy matcher, run on its own, finds the same limbs and hips
    fuzzy = match_names(source, FUZZY)
    limbs = [f"J_Bip_{s}_{p}" for s in "LR" for p in LIMB_JOINTS] + ["J_Bip_C_Hips", "J_Bip_C_Head"]
    assert {k: fuzzy.mapping.get(k) for k in limbs} == {k: match.mapping[k] for k in limbs}


BIPED = {"J_Bip_C_Hips": "Bip01 Pelvis", "J_Bip_C_Spine": "Bip01 Spine", "J_Bip_C_Chest": "Bip01 Spine1",
         "J_Bip_C_UpperChest": "Bip01 Spine2", "J_Bip_C_Neck": "Bip01 Neck", "J_Bip_C_Head": "Bip01 Head",
         "J_Bip_C_HeadTop_End": "Bip01 HeadNub"}
for _side in "LR":
    BIPED.update({f"J_Bip_{_side}_{p}": f"Bip01 {_side} {b}" for p, b in (
        ("Shoulder", "Clavicle"), ("UpperArm", "UpperArm"), ("LowerArm", "Forearm"), ("Hand", "Hand"),
        ("HandTip_End", "Finger2"), ("UpperLeg", "Thigh"), ("LowerLeg", "Calf"), ("Foot", "Foot"),
        ("ToeBase", "Toe0"))})


def test_fuzzy_fallback_maps_a_renamed_skeleton():
    skeleton = tpose()
    motion = random_motion(skeleton, 8, seed=1)
    source = rename(motion, [BIPED[n] for n in BODY_JOINTS])
    match = match_names(source)
    assert match.convention == FUZZY
    assert match.missing == ()
    assert dict(match.mapping) == BIPED
    result = retarget(source, skeleton)
    np.testing.assert_allclose(result.motion.global_positions(), motion.global_positions(), atol=1e-3)


CMU_3DSMAX = {"J_Bip_C_Hips": "Hips", "J_Bip_C_Spine": "lowerback", "J_Bip_C_Chest": "Chest",
              "J_Bip_C_UpperChest": "Chest2", "J_Bip_C_Neck": "Neck", "J_Bip_C_Head": "Head",
              "J_Bip_C_HeadTop_End": "HeadEnd"}
for _side, _word in (("L", "Left"), ("R", "Right")):
    CMU_3DSMAX.update({f"J_Bip_{_side}_{p}": n.format(w=_word, s=_side.lower()) for p, n in (
        ("Shoulder", "{w}Collar"), ("UpperArm", "{w}Shoulder"), ("LowerArm", "{w}Elbow"), ("Hand", "{w}Wrist"),
        ("HandTip_End", "{s}hand"), ("UpperLeg", "{w}Hip"), ("LowerLeg", "{w}Knee"), ("Foot", "{w}Ankle"),
        ("ToeBase", "{w}Toe"))})


def test_fuzzy_reads_cmu_3dsmax_names():
    # LeftShoulder is the upper arm here, LeftCollar the clavicle; "lhand" (a side glued to a
    # word) hangs below LeftWrist, the hand
    source = rename(random_motion(tpose(), 1, seed=2), [CMU_3DSMAX[n] for n in BODY_JOINTS])
    fuzzy = match_names(source, FUZZY).mapping
    table = match_names(source, "cmu_3dsmax").mapping
    assert {k: fuzzy.get(k) for k in CORE_BODY_JOINTS} == {k: table[k] for k in CORE_BODY_JOINTS}


def makehuman_default_rig() -> tuple[Skeleton, dict[str, str]]:
    """A T-pose skeleton named like MakeHuman's default rig, whose upper arms, forearms, thighs
    and shins are split in two (…01 above …02), with the VRoid joint each …01 joint stands for."""
    body = tpose()
    vroid = {"J_Bip_C_Hips": "root", "J_Bip_C_Spine": "spine05", "J_Bip_C_Chest": "spine03",
             "J_Bip_C_UpperChest": "spine01", "J_Bip_C_Neck": "neck01", "J_Bip_C_Head": "head",
             "J_Bip_C_HeadTop_End": "head_end"}
    for side in "LR":
        vroid.update({f"J_Bip_{side}_{p}": f"{n}.{side}" for p, n in (
            ("Shoulder", "clavicle"), ("UpperArm", "upperarm01"), ("LowerArm", "lowerarm01"), ("Hand", "wrist"),
            ("HandTip_End", "finger3-1"), ("UpperLeg", "upperleg01"), ("LowerLeg", "lowerleg01"),
            ("Foot", "foot"), ("ToeBase", "toe1-1"))})
    names = [vroid[n] for n in BODY_JOINTS]
    parents = [vroid[BODY_JOINTS[p]] if p >= 0 else None for p in BODY_PARENTS]
    positions = list(body.positions)
    for side in "LR":
        for upper, lower in (("upperarm", "lowerarm"), ("lowerarm", "wrist"), ("upperleg", "lowerleg"),
                             ("lowerleg", "foot")):
            top = f"{upper}01.{side}"
            below = f"{lower}01.{side}" if lower in ("lowerarm", "lowerleg") else f"{lower}.{side}"
            half = f"{upper}02.{side}"
            names.append(half)
            parents.append(top)
            positions.append((body.positions[names.index(top)] + body.positions[names.index(below)]) / 2)
            parents[names.index(below)] = half
    skeleton = Skeleton.from_parent_names(names, parents, np.array(positions), ["body"] * len(names))
    return skeleton, vroid


def test_makehuman_default_rig_by_table_and_by_fuzzy_matching():
    skeleton, vroid = makehuman_default_rig()
    source = random_motion(skeleton, 8, seed=7)
    match = match_names(source)
    assert match.convention == "makehuman" and match.missing == ()
    assert all(match.mapping[k] == vroid[k] for k in CORE_BODY_JOINTS)
    fuzzy = match_names(source, FUZZY).mapping
    assert {k: fuzzy.get(k) for k in CORE_BODY_JOINTS} == {k: vroid[k] for k in CORE_BODY_JOINTS}
    # the split limbs still point where the source's point: onto a VRoid T-pose body
    target = tpose()
    result = retarget(source, target)
    src = source.global_positions()
    tgt = result.motion.global_positions()
    for side in "LR":
        for a, b in (("upperarm01", "lowerarm01"), ("upperleg01", "lowerleg01")):
            s_vec = src[:, skeleton.index(f"{b}.{side}")] - src[:, skeleton.index(f"{a}.{side}")]
            t_vec = tgt[:, target.index(f"J_Bip_{side}_{'LowerArm' if 'arm' in a else 'LowerLeg'}")] \
                - tgt[:, target.index(f"J_Bip_{side}_{'UpperArm' if 'arm' in a else 'UpperLeg'}")]
            assert angles_deg(s_vec, t_vec).max() < 1e-2


def test_convention_can_be_forced_and_is_checked():
    source = random_motion(tpose(), 2, seed=3)
    assert match_names(source, "vroid").convention == "vroid"
    assert match_names(source, "bandai").mapping == {}
    with pytest.raises(DriveValueError, match="unknown naming convention"):
        match_names(source, "blender")
    assert [t.name for t in TABLES] == ["vroid", "vrm", "mixamo", "bandai", "biovision", "cmu_3dsmax", "cmu_mb",
                                        "makehuman"]


# --- rotations ------------------------------------------------------------------------------------


def test_retarget_onto_own_skeleton_reproduces_the_motion():
    skeleton = tpose()
    motion = random_motion(skeleton, 16, seed=4)
    result = retarget(motion, skeleton)
    assert (result.convention, result.missing, result.root_scale) == ("vroid", (), pytest.approx(1.0))
    assert result.motion.joint_names == skeleton.names
    np.testing.assert_allclose(result.motion.global_positions(), motion.global_positions(), atol=1e-3)
    # the twist is kept too: every joint with a child turns exactly as in the source
    inner = [i for i, n in enumerate(BODY_JOINTS) if i in BODY_PARENTS]
    dots = np.abs(np.sum(result.motion.rotations[:, inner] * motion.rotations[:, inner], axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-4)


def test_secondary_joints_get_identity(character_skeleton):
    body = np.array([g == "body" for g in character_skeleton.groups])
    motion = random_motion(character_skeleton, 6, seed=5, moving=body)
    result = retarget(motion, character_skeleton)
    assert result.motion.joint_names == character_skeleton.names
    np.testing.assert_allclose(result.motion.global_positions(), motion.global_positions(), atol=1e-3)
    np.testing.assert_allclose(np.abs(result.motion.rotations[:, ~body, 0]), 1.0, atol=1e-6)


def apose(tilt_deg: float = 40.0) -> Skeleton:
    """The T-pose body with both arms (from the upper arm down) lowered by `tilt_deg`."""
    body = tpose()
    positions = body.positions.astype(np.float64)
    for side, sign in (("L", -1), ("R", 1)):
        pivot = positions[body.index(f"J_Bip_{side}_UpperArm")].copy()
        angle = np.radians(sign * tilt_deg)
        turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
        for part in ("LowerArm", "Hand", "HandTip_End"):
            j = body.index(f"J_Bip_{side}_{part}")
            positions[j] = pivot + turn @ (positions[j] - pivot)
    return Skeleton(body.names, body.parents, positions, body.groups)


def test_t_pose_source_onto_a_pose_rig_and_back():
    pairs = [(f"J_Bip_{s}_{a}", f"J_Bip_{s}_{b}") for s in "LR" for a, b in (
        ("Shoulder", "UpperArm"), ("UpperArm", "LowerArm"), ("LowerArm", "Hand"), ("Hand", "HandTip_End"),
        ("UpperLeg", "LowerLeg"), ("LowerLeg", "Foot"))] + [("J_Bip_C_Neck", "J_Bip_C_Head")]
    legs = [BODY_JOINTS.index(f"J_Bip_{s}_{p}") for s in "LR" for p in ("UpperLeg", "LowerLeg", "Foot")]
    for source_body, target in ((tpose(), apose()), (apose(), tpose())):
        source = random_motion(source_body, 10, seed=8)
        src, tgt = source.global_positions(), retarget(source, target).motion.global_positions()
        for a, b in pairs:
            s_vec = src[:, target.index(b)] - src[:, target.index(a)]
            t_vec = tgt[:, target.index(b)] - tgt[:, target.index(a)]
            assert angles_deg(s_vec, t_vec).max() < 1e-2, (a, b)
        # frame 0 is the source at rest: the rig's legs stand at rest, on the ground
        np.testing.assert_allclose(tgt[0, legs], target.positions[legs], atol=1e-4)


def local_bend_z(motion: Motion, skeleton: Skeleton, upper: str, lower: str, end: str) -> float:
    """Mean z (forward) of the lower bone's direction in the upper joint's frame over the frames
    where the joint between them bends more than 20 degrees (nan if never)."""
    world = motion.global_transforms().astype(np.float64)
    u, m, e = (skeleton.index(n) for n in (upper, lower, end))
    local = np.einsum("tji,tj->ti", world[:, u, :3, :3], world[:, e, :3, 3] - world[:, m, :3, 3])
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    rest = skeleton.positions[e] - skeleton.positions[m]
    bent = local @ (rest / np.linalg.norm(rest)) < np.cos(np.radians(20))
    return float(local[bent, 2].mean()) if bent.any() else float("nan")


@real_file
def test_real_clips_keep_bone_directions(path):
    source = read_clip(path)
    skeleton = tpose(1.6)
    result = retarget(source, skeleton)
    assert result.convention == expected_convention(path)
    src_pos = source.global_positions().astype(np.float64)
    tgt_pos = result.motion.global_positions().astype(np.float64)
    index = {n.split(":")[-1]: i for i, n in enumerate(source.joint_names)}
    worst = {}
    for side, word in (("L", "Left"), ("R", "Right")):
        names = [p.replace("{Side}", word).replace("{S}", side) for p in LIMB_NAMES[result.convention]]
        for bone, a, b in BONES:
            src = src_pos[:, index[names[b]]] - src_pos[:, index[names[a]]]
            tgt = (tgt_pos[:, skeleton.index(f"J_Bip_{side}_{LIMB_JOINTS[b]}")]
                   - tgt_pos[:, skeleton.index(f"J_Bip_{side}_{LIMB_JOINTS[a]}")])
            worst[f"{side} {bone}"] = float(angles_deg(src, tgt).max())
    assert max(worst.values()) < 10.0, worst
    # knees bend backwards and elbows forwards in the thigh's / upper arm's own frame (no limb is
    # rolled upside down by a twist)
    for side in "LR":
        knee = local_bend_z(result.motion, skeleton, *(f"J_Bip_{side}_{p}" for p in ("UpperLeg", "LowerLeg", "Foot")))
        elbow = local_bend_z(result.motion, skeleton, *(f"J_Bip_{side}_{p}" for p in ("UpperArm", "LowerArm", "Hand")))
        assert np.isnan(knee) or knee < -0.3, (side, knee)
        assert np.isnan(elbow) or elbow > 0.2, (side, elbow)
    feet = [skeleton.index(f"J_Bip_{s}_{p}") for s in "LR" for p in ("Foot", "ToeBase")]
    assert tgt_pos[:, feet, 1].min() >= skeleton.positions[feet, 1].min() - 1e-5


def test_real_clip_onto_generated_character(character_skeleton):
    path = next((p for p in REAL_FILES if p.name.startswith("bandai2_walk_")), None)
    if path is None:
        pytest.skip(f"{BVH_DIR} is absent")
    result = retarget(read_clip(path, 40), character_skeleton)
    secondary = np.array([g != "body" for g in character_skeleton.groups])
    assert secondary.any() and result.motion.joint_names == character_skeleton.names
    np.testing.assert_allclose(np.abs(result.motion.rotations[:, secondary, 0]), 1.0, atol=1e-6)
    assert 0.8 < result.root_scale < 1.2  # both legs are about 0.8 m


# --- root motion ----------------------------------------------------------------------------------


def walking_source(skeleton: Skeleton, frames: int = 10) -> Motion:
    """The skeleton walking 1 m along x and 2 m along z with the hips bobbing, legs swinging."""
    t = np.linspace(0.0, 1.0, frames)
    root = skeleton.positions[0] + np.stack([t, 0.03 * np.sin(6 * t), 2 * t], axis=1)
    rotations = np.tile(np.array([1.0, 0, 0, 0]), (frames, len(skeleton), 1))
    for side, sign in (("L", 1), ("R", -1)):
        swing = sign * 0.4 * np.sin(6 * t)
        rotations[:, skeleton.index(f"J_Bip_{side}_UpperLeg")] = np.stack(
            [np.cos(swing / 2), np.sin(swing / 2), 0 * t, 0 * t], axis=1)
    return skeleton_motion(skeleton, rotations, root, fps=30)


def test_root_motion_is_scaled_by_leg_length():
    target = tpose(1.6)
    source = walking_source(Skeleton(target.names, target.parents, target.positions * 2, target.groups))
    result = retarget(source, target)
    assert result.root_scale == pytest.approx(0.5)
    hips = result.motion.global_positions()[:, 0]
    src_hips = source.global_positions()[:, 0]
    np.testing.assert_allclose(hips[:, [0, 2]] - hips[0, [0, 2]], 0.5 * (src_hips[:, [0, 2]] - src_hips[0, [0, 2]]),
                               atol=1e-5)
    np.testing.assert_allclose(hips[0, [0, 2]], target.positions[0, [0, 2]], atol=1e-6)  # starts at the rig's place


def test_in_place_keeps_the_root_still_horizontally():
    target = tpose(1.6)
    result = retarget(walking_source(tpose(1.8)), target, in_place=True)
    hips = result.motion.global_positions()[:, 0]
    np.testing.assert_allclose(hips[:, [0, 2]], np.broadcast_to(target.positions[0, [0, 2]], (len(hips), 2)),
                               atol=1e-6)
    assert np.ptp(hips[:, 1]) > 0.01  # the bobbing stays


def test_feet_stay_above_the_ground():
    target = tpose(1.6)
    feet = [target.index(f"J_Bip_{s}_{p}") for s in "LR" for p in ("Foot", "ToeBase")]
    ground = target.positions[feet, 1].min()
    sinking = walking_source(target)
    root = sinking.root_translation - np.array([0.0, 0.4, 0.0]) * np.linspace(0, 1, sinking.frame_count)[:, None]
    for source in (sinking, Motion(sinking.joint_names, sinking.parents, sinking.offsets, sinking.rotations,
                                   root, sinking.fps)):
        low = retarget(source, target).motion.global_positions()[:, feet, 1].min(axis=1)
        assert low.min() == pytest.approx(ground, abs=1e-5)  # the lowest moment stands on the ground
        assert np.all(low >= ground - 1e-5) and ground >= 0


def test_bad_targets_and_sources():
    skeleton = tpose()
    motion = random_motion(skeleton, 2, seed=6)
    no_hips = Skeleton(tuple(n.replace("Hips", "Pelvis") for n in skeleton.names), skeleton.parents,
                       skeleton.positions, skeleton.groups)
    with pytest.raises(DriveValueError, match="J_Bip_C_Hips"):
        retarget(motion, no_hips)
    with pytest.raises(DriveValueError, match="no body joints"):
        retarget(rename(motion, [f"bone{i}" for i in range(len(skeleton))]), skeleton)

"""Skeleton invariants, name maps, and the rig file format with its error paths."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.rig import Rig, SkinWeights, read_rig, write_rig
from drive_core.skeleton import (BODY_JOINTS, BODY_PARENTS, CORE_BODY_JOINTS, MAKEHUMAN_GAME_ENGINE, MIXAMO,
                                 VRM_HUMANOID, Skeleton, group_from_name, to_vroid_names)


def body_skeleton(seed=0) -> Skeleton:
    pos = np.random.default_rng(seed).uniform(-1, 1, size=(25, 3))
    return Skeleton(BODY_JOINTS, np.array(BODY_PARENTS), pos, ("body",) * 25)


def test_body_set_is_25_joints_rooted_at_the_hips_with_parents_first():
    assert len(BODY_JOINTS) == 25 and len(set(BODY_JOINTS)) == 25
    assert CORE_BODY_JOINTS == BODY_JOINTS[:22]
    sk = body_skeleton()
    assert sk.parents[0] == -1 and (sk.parents[1:] >= 0).all()
    assert len(sk.bones()) == 24
    assert sk.names[sk.parents[sk.index("J_Bip_C_HeadTop_End")]] == "J_Bip_C_Head"


def test_every_convention_maps_the_22_core_bones_and_back():
    for table in (VRM_HUMANOID, MIXAMO, MAKEHUMAN_GAME_ENGINE):
        assert set(CORE_BODY_JOINTS) <= set(table)
        assert len(set(table.values())) == len(table)
    assert to_vroid_names(["mixamorig:LeftForeArm", "Hips", "Tail"], "mixamo") == [
        "J_Bip_L_LowerArm", "J_Bip_C_Hips", "Tail"]
    assert to_vroid_names(["thigh_r", "leftToes"], "makehuman") == ["J_Bip_R_UpperLeg", "leftToes"]
    assert to_vroid_names(["leftToes"], "vrm") == ["J_Bip_L_ToeBase"]
    with pytest.raises(DriveValueError):
        to_vroid_names(["a"], "bvh")


@pytest.mark.parametrize("name,group", [
    ("J_Sec_Hair1_01", "hair"), ("FrontHair_Center_L", "hair"), ("B_PTail1", "hair"),
    ("J_Sec_L_SkirtBack0_01", "cloth"), ("J_Sec_R_CoatSkirtSide1_01", "cloth"),
    ("J_Opt_L_CatEar1_01", "accessory"), ("b_Tail01_012", "accessory"),
    ("LeftForeArm", "body"), ("J_Bip_L_Shoulder", "body"), ("Head", "body"),
])
def test_group_from_name(name, group):
    assert group_from_name(name) == group


def test_invalid_skeletons_are_rejected_with_the_reason():
    names, pos = ("a", "b", "c"), np.zeros((3, 3))
    with pytest.raises(DriveValueError, match="come before"):
        Skeleton(names, np.array([-1, 2, 0]), pos, ("body",) * 3)
    with pytest.raises(DriveValueError, match="duplicate"):
        Skeleton(("a", "a", "c"), np.array([-1, 0, 0]), pos, ("body",) * 3)
    with pytest.raises(DriveValueError, match="NaN"):
        Skeleton(names, np.array([-1, 0, 0]), np.full((3, 3), np.nan), ("body",) * 3)
    with pytest.raises(DriveValueError, match="group"):
        Skeleton(names, np.array([-1, 0, 0]), pos, ("body", "hat", "body"))


def test_from_parent_names_orders_parents_first_and_detects_cycles():
    sk = Skeleton.from_parent_names(["hand", "arm", "root"], ["arm", "root", None], np.eye(3))
    assert sk.names == ("root", "arm", "hand") and list(sk.parents) == [-1, 0, 1]
    np.testing.assert_array_equal(sk.positions[2], [1, 0, 0])
    with pytest.raises(DriveValueError, match="cycle"):
        Skeleton.from_parent_names(["a", "b"], ["b", "a"], np.zeros((2, 3)))


def test_subset_reattaches_children_to_the_nearest_kept_ancestor():
    sk = body_skeleton()
    keep = np.ones(25, bool)
    keep[sk.index("J_Bip_L_LowerArm")] = False
    small, remap = sk.subset(keep)
    assert len(small) == 24 and remap[sk.index("J_Bip_L_LowerArm")] == -1
    hand = small.index("J_Bip_L_Hand")
    assert small.names[small.parents[hand]] == "J_Bip_L_UpperArm"


def test_rig_round_trip_with_skin(tmp_path):
    sk = body_skeleton()
    rng = np.random.default_rng(1)
    skin = SkinWeights.from_dense(rng.normal(size=(200, 3)), rng.uniform(size=(200, 25)))
    write_rig(tmp_path / "char.rig.json", Rig(sk, skin, source="char.ply"))
    doc = json.loads((tmp_path / "char.rig.json").read_text())
    assert doc["format"] == "drive-rig" and doc["skin"] == "char.rig.npz" and doc["source"] == "char.ply"
    back = read_rig(tmp_path / "char.rig.json")
    assert back.skeleton.names == sk.names
    np.testing.assert_array_equal(back.skeleton.parents, sk.parents)
    np.testing.assert_allclose(back.skeleton.positions, sk.positions, atol=1e-6)
    np.testing.assert_array_equal(back.skin.joint_index, skin.joint_index)
    np.testing.assert_array_equal(back.skin.joint_weight, skin.joint_weight)


def test_skeleton_only_file_has_no_skin(tmp_path):
    write_rig(tmp_path / "s.rig.json", Rig(body_skeleton()))
    assert "skin" not in json.loads((tmp_path / "s.rig.json").read_text())
    assert read_rig(tmp_path / "s.rig.json").skin is None


def test_from_dense_keeps_the_top_four_and_renormalises():
    w = np.array([[0.1, 0.2, 0.3, 0.15, 0.25]])
    skin = SkinWeights.from_dense(np.zeros((1, 3)), w)
    assert list(skin.joint_index[0]) == [2, 4, 1, 3]
    np.testing.assert_allclose(skin.joint_weight[0], np.array([0.3, 0.25, 0.2, 0.15]) / 0.9, rtol=1e-6)
    np.testing.assert_allclose(skin.dense(5)[0], [0, 0.2 / 0.9, 0.3 / 0.9, 0.15 / 0.9, 0.25 / 0.9], rtol=1e-6)


def write_doc(path, joints, **extra):
    doc = {"format": "drive-rig", "version": 1, "source": "", "units": "m", "up": "+Y", "joints": joints, **extra}
    path.write_text(json.dumps(doc))
    return path


J = lambda name, parent, group="body": {"name": name, "parent": parent, "position": [0, 1 + len(name) + ord(name[0]) / 100, 2],  # noqa: E731
                                       "group": group}


@pytest.mark.parametrize("joints,message", [
    ([J("a", -1), J("b", 2), J("c", 0)], "comes before its parent"),
    ([J("a", -1), J("b", 2), J("c", 1)], "cycle"),
    ([J("a", 1), J("b", 0)], "cycle"),
    ([J("a", -1), J("b", 5)], "out of range"),
    ([J("a", -1), {"name": "b", "parent": 0, "position": [0, "x", 1]}], "three numbers"),
    ([J("a", -1), J("b", 0, "hats")], "group"),
    ([J("a", -1), J("a", 0)], "duplicate"),
])
def test_bad_rig_files_name_the_file_and_the_problem(tmp_path, joints, message):
    path = write_doc(tmp_path / "bad.rig.json", joints)
    with pytest.raises(DriveFormatError, match=message) as info:
        read_rig(path)
    assert "bad.rig.json" in str(info.value)


def test_bad_skin_files(tmp_path):
    path = write_doc(tmp_path / "r.rig.json", [J("a", -1), J("b", 0)], skin="r.rig.npz")
    with pytest.raises(DriveFormatError, match="missing"):
        read_rig(path)
    np.savez(tmp_path / "r.rig.npz", points=np.zeros((2, 3)), joint_index=np.zeros((2, 4), np.int32),
             joint_weight=np.array([[0.5, 0.2, 0, 0], [1, 0, 0, 0]], np.float32))
    with pytest.raises(DriveFormatError, match="sum to"):
        read_rig(path)
    np.savez(tmp_path / "r.rig.npz", points=np.zeros((1, 3)), joint_index=np.array([[7, 0, 0, 0]], np.int32),
             joint_weight=np.array([[1, 0, 0, 0]], np.float32))
    with pytest.raises(DriveFormatError, match="joint 7"):
        read_rig(path)
    np.savez(tmp_path / "r.rig.npz", points=np.array([[np.nan, 0, 0]]), joint_index=np.zeros((1, 4), np.int32),
             joint_weight=np.array([[1, 0, 0, 0]], np.float32))
    with pytest.raises(DriveFormatError, match="NaN"):
        read_rig(path)
    (tmp_path / "r.rig.npz").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(DriveFormatError, match="npz"):
        read_rig(path)
    path = write_doc(tmp_path / "s.rig.json", [J("a", -1), J("b", 0)], skin="../elsewhere.npz")
    with pytest.raises(DriveFormatError, match="beside"):
        read_rig(path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400))
def test_random_bytes_give_only_drive_errors(tmp_path, data):
    path = tmp_path / "fuzz.rig.json"
    path.write_bytes(data)
    with pytest.raises(DriveError):
        read_rig(path)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 30) | st.floats(allow_nan=True) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.sampled_from(
        ["name", "parent", "position", "group", "x"]), children, max_size=5),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(joints=st.lists(json_values, max_size=6), skin=st.none() | st.text(max_size=8))
def test_mutated_documents_load_or_raise_drive_errors(tmp_path, joints, skin):
    path = write_doc(tmp_path / "m.rig.json", joints, skin=skin)
    try:
        rig = read_rig(path)
    except DriveError:
        return
    assert len(rig.skeleton) == len(joints)

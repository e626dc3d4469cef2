"""Rig editing (app/editing.py), its AppState integration, and background re-skinning (app/reskin.py)."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from app.editing import RigEditor, default_mirror_plane, fresh_name
from app.reskin import DEBOUNCE_S, ReskinJob
from app.state import AppState
from drive_core.animation.springs import SpringRig
from drive_core.spring_params import SpringParams, default_params
from drive_core.errors import DriveValueError
from drive_core.rig import Rig, SkinWeights
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, Skeleton

torch.set_num_threads(1)

#: Rest heads of BODY_JOINTS for a 1.7 m character in T-pose, Y up, facing +Z, left at +X.
_LEFT = {"Shoulder": (0.05, 1.35, 0.0), "UpperArm": (0.15, 1.35, 0.0), "LowerArm": (0.40, 1.35, 0.0),
         "Hand": (0.65, 1.35, 0.0), "UpperLeg": (0.10, 0.85, 0.0), "LowerLeg": (0.10, 0.45, 0.0),
         "Foot": (0.10, 0.08, 0.0), "ToeBase": (0.10, 0.02, 0.10), "HandTip_End": (0.80, 1.35, 0.0)}
_CENTRE = {"Hips": (0.0, 0.9, 0.0), "Spine": (0.0, 1.0, 0.0), "Chest": (0.0, 1.1, 0.0), "UpperChest": (0.0, 1.2, 0.0),
           "Neck": (0.0, 1.4, 0.0), "Head": (0.0, 1.5, 0.0), "HeadTop_End": (0.0, 1.7, 0.0)}
HAIR = ("J_Sec_Hair1_01", "J_Sec_Hair1_02", "J_Sec_Hair1_03")


def head_position(name: str) -> tuple[float, float, float]:
    side, part = name.split("_", 3)[2:]
    if side == "C":
        return _CENTRE[part]
    x, y, z = _LEFT[part]
    return (x if side == "L" else -x, y, z)


def vroid_skeleton() -> Skeleton:
    """The 25 body joints plus a three-joint hair chain behind the head (joints 25..27)."""
    head = BODY_JOINTS.index("J_Bip_C_Head")
    positions = [head_position(n) for n in BODY_JOINTS] + [(0.0, 1.6, -0.1), (0.0, 1.45, -0.12), (0.0, 1.3, -0.13)]
    return Skeleton(BODY_JOINTS + HAIR, np.array(BODY_PARENTS + (head, 25, 26)), np.array(positions),
                    ("body",) * 25 + ("hair",) * 3)


def nearest_two_skin(skeleton: Skeleton, n: int = 300, seed: int = 0) -> SkinWeights:
    """Points scattered around the joints, each weighted 0.7 / 0.3 to its two nearest joints."""
    rng = np.random.default_rng(seed)
    points = skeleton.positions[rng.integers(len(skeleton), size=n)] + rng.normal(scale=0.03, size=(n, 3))
    order = np.argsort(np.linalg.norm(points[:, None] - skeleton.positions[None], axis=2), axis=1)
    index = np.zeros((n, 4), dtype=np.int32)
    weight = np.zeros((n, 4), dtype=np.float32)
    index[:, :2], weight[:, 0], weight[:, 1] = order[:, :2], 0.7, 0.3
    return SkinWeights(points, index, weight)


def make_editor(**kw) -> RigEditor:
    sk = vroid_skeleton()
    return RigEditor(Rig(sk, nearest_two_skin(sk), "char.ply"), **kw)


def named_weights(rig: Rig) -> list[dict[str, float]]:
    """Per point: joint name -> total weight (zero weights left out)."""
    out = []
    for idx, w in zip(rig.skin.joint_index, rig.skin.joint_weight):
        row: dict[str, float] = {}
        for i, v in zip(idx, w):
            if v > 0:
                row[rig.skeleton.names[i]] = row.get(rig.skeleton.names[i], 0.0) + float(v)
        out.append(row)
    return out


def assert_same_weights(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            assert ra[k] == pytest.approx(rb[k], abs=1e-6)


J = BODY_JOINTS.index


# ---------------------------------------------------------------------- moving and history
def test_move_undo_redo_and_a_new_edit_clears_redo():
    ed = make_editor()
    start = ed.skeleton.positions.copy()
    hand = J("J_Bip_L_Hand")
    ed.move(hand, (0.7, 1.3, 0.05))
    assert ed.skin_stale and ed.can_undo() and not ed.can_redo()
    moved = ed.skeleton.positions.copy()
    np.testing.assert_array_equal(moved[hand], np.float32([0.7, 1.3, 0.05]))
    np.testing.assert_array_equal(np.delete(moved, hand, 0), np.delete(start, hand, 0))  # children stay
    assert ed.undo() == "Move J_Bip_L_Hand"
    np.testing.assert_array_equal(ed.skeleton.positions, start)
    assert not ed.skin_stale  # back to the state the skin was made for
    assert ed.redo_label() == "Move J_Bip_L_Hand" and ed.redo() == "Move J_Bip_L_Hand"
    np.testing.assert_array_equal(ed.skeleton.positions, moved)
    ed.undo()
    ed.move(J("J_Bip_C_Head"), (0.0, 1.52, 0.0))
    assert not ed.can_redo() and ed.redo() is None
    assert ed.undo() == "Move J_Bip_C_Head" and ed.undo() is None and not ed.can_undo()


def test_a_drag_of_twenty_updates_is_one_undo_step_and_cancel_restores():
    ed = make_editor()
    start = ed.skeleton.positions.copy()
    rev = ed.revision
    ed.begin_drag(J("J_Bip_L_LowerArm"))
    for k in range(1, 21):
        ed.drag_to((0.40, 1.35 - 0.01 * k, 0.0))
    assert ed.revision == rev + 20 and ed.dragging
    with pytest.raises(DriveValueError, match="dragging"):
        ed.rename(0, "Root")
    assert ed.end_drag() == "Move J_Bip_L_LowerArm"
    assert ed.skeleton.positions[J("J_Bip_L_LowerArm"), 1] == pytest.approx(1.15)
    assert ed.undo() == "Move J_Bip_L_LowerArm" and not ed.can_undo()
    np.testing.assert_array_equal(ed.skeleton.positions, start)

    ed.begin_drag(J("J_Bip_L_LowerArm"))
    ed.drag_to((0.5, 1.0, 0.0))
    ed.cancel_drag()
    np.testing.assert_array_equal(ed.skeleton.positions, start)
    assert not ed.can_undo() and not ed.skin_stale


def test_mirror_of_pairs_vroid_and_generic_names():
    ed = make_editor()
    for left in ("J_Bip_L_Hand", "J_Bip_L_UpperLeg", "J_Bip_L_HandTip_End"):
        right = left.replace("_L_", "_R_")
        assert ed.mirror_of(J(left)) == J(right) and ed.mirror_of(J(right)) == J(left)
    assert ed.mirror_of(J("J_Bip_C_Spine")) is None and ed.mirror_of(25) is None
    names = ("Hips", "hand.L", "hand.R", "LeftArm", "RightArm", "J_Sec_L_Bust1", "J_Sec_R_Bust1", "arm_l", "arm_r")
    sk = Skeleton(names, np.array([-1] + [0] * 8), np.zeros((9, 3)), ("body",) * 9)
    generic = RigEditor(Rig(sk))
    assert [sk.names[generic.mirror_of(j)] for j in range(1, 9)] == list(names[2:3] + names[1:2] + names[4:5] +
                                                                         names[3:4] + names[6:7] + names[5:6] +
                                                                         names[8:9] + names[7:8])
    assert generic.mirror_of(0) is None


def test_mirror_move_reflects_across_the_characters_own_plane():
    # The character turned 90° about Y and moved: its left (+X) is now the file's -Z, its hips at (1, 0.9, 2).
    turn = np.array([[0.0, 0, 1, 1], [0, 1, 0, 0], [-1, 0, 0, 2], [0, 0, 0, 1]])
    sk = vroid_skeleton().transformed(turn)
    ed = RigEditor(Rig(sk, nearest_two_skin(sk)))
    point, normal = default_mirror_plane(sk)
    np.testing.assert_allclose(point, [1.0, 0.9, 2.0], atol=1e-6)
    np.testing.assert_allclose(normal, [0.0, 0.0, -1.0], atol=1e-6)
    ed.move(J("J_Bip_L_Hand"), (1.1, 1.3, 1.2), mirror=True)
    np.testing.assert_allclose(ed.skeleton.positions[J("J_Bip_R_Hand")], [1.1, 1.3, 2.8], atol=1e-6)  # z: 4 - 1.2
    assert ed.undo() == "Move J_Bip_L_Hand and J_Bip_R_Hand"
    np.testing.assert_array_equal(ed.skeleton.positions, sk.positions)
    # an explicit plane, and a drag with mirror
    ed = RigEditor(Rig(sk), mirror_plane=((0.0, 0.0, 0.0), (1.0, 1.0, 0.0)))
    ed.begin_drag(J("J_Bip_R_Foot"), mirror=True)
    ed.drag_to((1.0, 0.0, 0.5))
    ed.end_drag()
    np.testing.assert_allclose(ed.skeleton.positions[J("J_Bip_L_Foot")], [0.0, -1.0, 0.5], atol=1e-6)
    assert ed.undo() and not ed.can_undo()


# ---------------------------------------------------------------------- structure
def test_reparent_keeps_parents_first_and_every_weight_on_its_joint():
    ed = make_editor()
    before = named_weights(ed.rig)
    positions = dict(zip(ed.skeleton.names, ed.skeleton.positions.tolist()))
    # hang the whole left arm (from the upper arm down) off the hair tip, which comes after it
    ed.reparent(J("J_Bip_L_UpperArm"), 27)
    sk = ed.skeleton
    assert all(sk.parents[j] < j for j in range(len(sk)))
    assert sk.names[sk.parents[sk.index("J_Bip_L_UpperArm")]] == "J_Sec_Hair1_03"
    assert sk.names[sk.parents[sk.index("J_Bip_L_Hand")]] == "J_Bip_L_LowerArm"
    assert sk.index("J_Bip_L_UpperArm") > sk.index("J_Sec_Hair1_03")
    assert dict(zip(sk.names, sk.positions.tolist())) == positions
    assert_same_weights(named_weights(ed.rig), before)
    assert ed.skin_stale and ed.undo() == "Reparent J_Bip_L_UpperArm to J_Sec_Hair1_03"
    assert ed.skeleton.names == BODY_JOINTS + HAIR

    rev, rig = ed.revision, ed.rig
    for joint, parent in ((J("J_Bip_C_Spine"), J("J_Bip_L_Hand")), (J("J_Bip_C_Spine"), J("J_Bip_C_Spine")),
                          (0, 26)):
        with pytest.raises(DriveValueError, match="own descendant"):
            ed.reparent(joint, parent)
    assert ed.rig is rig and ed.revision == rev and ed.redo_label() == "Reparent J_Bip_L_UpperArm to J_Sec_Hair1_03"


def test_delete_hangs_children_from_the_grandparent_and_gives_it_the_weights():
    ed = make_editor()
    before = named_weights(ed.rig)
    ed.delete(J("J_Bip_L_LowerArm"))
    sk = ed.skeleton
    assert len(sk) == 27 and "J_Bip_L_LowerArm" not in sk.names
    assert sk.names[sk.parents[sk.index("J_Bip_L_Hand")]] == "J_Bip_L_UpperArm"
    expected = []
    for row in before:
        row = dict(row)
        moved = row.pop("J_Bip_L_LowerArm", 0.0)
        if moved:
            row["J_Bip_L_UpperArm"] = row.get("J_Bip_L_UpperArm", 0.0) + moved
        expected.append(row)
    assert any("J_Bip_L_LowerArm" in row for row in before)
    assert_same_weights(named_weights(ed.rig), expected)
    np.testing.assert_allclose(ed.rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-6)
    with pytest.raises(DriveValueError, match="root"):
        ed.delete(0)
    assert ed.undo() == "Delete J_Bip_L_LowerArm" and len(ed.skeleton) == 28


def test_replace_skeleton_is_one_step_carrying_weights_by_name_to_surviving_ancestors():
    """A re-decoded skeleton: the hair chain's last two joints gone, a new strand, the joints in
    another order. Weights of a joint still there follow its name; those of a joint gone go to
    its nearest ancestor still there (Hair1_02 and _03 -> Hair1_01)."""
    ed = make_editor()
    ed.set_spring_params(25, SpringParams(stiffness=0.3))
    before, rig = named_weights(ed.rig), ed.rig
    old = ed.skeleton
    head = old.index("J_Bip_C_Head")
    names = ("J_Sec_Hair2_01",) + BODY_JOINTS + ("J_Sec_Hair1_01",)
    parents = [None] + [None if p < 0 else old.names[p] for p in BODY_PARENTS] + [old.names[head]]
    parents[0] = old.names[head]
    positions = np.vstack([[0.05, 1.6, -0.1], old.positions[:25], old.positions[25:26] + 0.01])
    new = Skeleton.from_parent_names(names, parents, positions, ("hair",) + ("body",) * 25 + ("hair",))
    ed.replace_skeleton(new, "Secondary density")
    assert ed.skeleton is new and ed.skin_stale and ed.undo_label() == "Secondary density"
    expected = []
    for row in before:
        row = dict(row)
        for gone in HAIR[1:]:
            moved = row.pop(gone, 0.0)
            if moved:
                row[HAIR[0]] = row.get(HAIR[0], 0.0) + moved
        expected.append(row)
    assert any(HAIR[2] in row for row in before)
    assert_same_weights(named_weights(ed.rig), expected)
    assert ed.rig.springs == {HAIR[0]: SpringParams(stiffness=0.3)}  # the chain root is still there
    # the same skeleton again: no step; merged changes of one slider drag: one step
    revision = ed.revision
    ed.replace_skeleton(new, "Secondary density")
    assert ed.revision == revision
    ed.replace_skeleton(old, "Secondary density", merge=True)
    ed.replace_skeleton(new, "Secondary density", merge=True)
    assert ed.skeleton is new
    assert ed.undo() == "Secondary density" and ed.rig is rig and not ed.skin_stale
    # with its own skin (a re-sampled rig): not stale
    skin = nearest_two_skin(new, seed=1)
    ed.replace_skeleton(new, "Re-sample hair", skin)
    assert ed.rig.skin is skin and not ed.skin_stale and ed.undo() == "Re-sample hair"
    ed.begin_drag(0)
    with pytest.raises(DriveValueError, match="dragging"):
        ed.replace_skeleton(new, "Secondary density")


def test_insert_in_bone_at_the_midpoint_and_add_child_with_unique_names():
    ed = make_editor()
    hand = J("J_Bip_L_Hand")
    new = ed.insert_in_bone(hand)
    sk = ed.skeleton
    assert sk.names[new] == "J_Bip_L_LowerArm_1" and sk.groups[new] == "body"
    np.testing.assert_allclose(sk.positions[new], [0.525, 1.35, 0.0], atol=1e-6)
    assert sk.parents[sk.index("J_Bip_L_Hand")] == new and sk.names[sk.parents[new]] == "J_Bip_L_LowerArm"
    assert all(sk.parents[j] < j for j in range(len(sk)))
    with pytest.raises(DriveValueError, match="root"):
        ed.insert_in_bone(0)

    tip = ed.skeleton.index("J_Sec_Hair1_03")
    a = ed.add_child(tip)
    b = ed.add_child(tip)
    sk = ed.skeleton
    assert (sk.names[a], sk.names[b]) == ("J_Sec_Hair1_04", "J_Sec_Hair1_05")
    assert sk.groups[a] == "hair" and sk.parents[a] == tip
    np.testing.assert_allclose(sk.positions[a], [0.0, 1.225, -0.135], atol=1e-6)  # half the 02 -> 03 bone further
    assert fresh_name("J_Bip_L_Hand", {"J_Bip_L_Hand_1"}) == "J_Bip_L_Hand_2"
    assert ed.undo() == "Add J_Sec_Hair1_05" and ed.undo() == "Add J_Sec_Hair1_04"
    assert ed.undo() == "Insert J_Bip_L_LowerArm_1" and ed.skeleton.names == BODY_JOINTS + HAIR


def test_rename_and_set_group_refuse_bad_values_without_a_step():
    ed = make_editor()
    rev = ed.revision
    for call, match in ((lambda: ed.rename(1, "J_Bip_C_Hips"), "already named"), (lambda: ed.rename(1, "  "), "empty"),
                        (lambda: ed.set_group(1, "fur"), "unknown group"), (lambda: ed.set_group(0, "hair"), "root"),
                        (lambda: ed.move(99, (0, 0, 0)), "no joint 99"), (lambda: ed.move(1, (0, np.nan, 0)), "finite"),
                        (lambda: ed.set_spring_params(1, default_params("hair")), "body joint")):
        with pytest.raises(DriveValueError, match=match):
            call()
    assert ed.revision == rev and not ed.can_undo()
    ed.rename(1, "Spine")
    assert ed.skeleton.names[1] == "Spine" and not ed.skin_stale  # names do not change the weights
    ed.set_group(25, "cloth")
    assert ed.skeleton.groups[25] == "cloth" and ed.skin_stale
    assert ed.undo() == "Set J_Sec_Hair1_01 to cloth" and ed.undo() == "Rename J_Bip_C_Spine to Spine"


def test_set_skin_is_not_a_step_and_undo_brings_back_the_matching_skin():
    ed = make_editor()
    first = ed.rig.skin
    ed.move(J("J_Bip_L_Hand"), (0.7, 1.3, 0.0))
    assert ed.skin_stale and ed.rig.skin is first
    fresh = nearest_two_skin(ed.skeleton, seed=1)
    skin_rev = ed.skin_revision
    ed.set_skin(fresh)
    assert not ed.skin_stale and ed.rig.skin is fresh and ed.skin_revision == skin_rev + 1
    assert ed.undo() == "Move J_Bip_L_Hand"
    assert ed.rig.skin is first and not ed.skin_stale
    ed.redo()
    assert ed.rig.skin is fresh and not ed.skin_stale
    with pytest.raises(DriveValueError, match="covers"):
        ed.set_skin(nearest_two_skin(ed.skeleton, n=10))


def test_history_is_capped():
    from app.editing import HISTORY_LIMIT

    ed = make_editor()
    for k in range(HISTORY_LIMIT + 5):
        ed.move(1, (0.0, 1.0 + 0.001 * (k + 1), 0.0))
    while ed.undo():
        pass
    assert ed.skeleton.positions[1, 1] == pytest.approx(1.005)


# ---------------------------------------------------------------------- snapping
def rings(centre_xz, radius, y0, y1, step=0.005, count=72) -> np.ndarray:
    """Points on circles about a vertical axis through centre_xz (x, z), from y0 to y1."""
    angles = np.arange(count) * 2 * np.pi / count
    ys = np.arange(y0, y1, step)
    x = centre_xz[0] + radius * np.cos(angles)
    z = centre_xz[1] + radius * np.sin(angles)
    return np.array([(xi, y, zi) for y in ys for xi, zi in zip(x, z)])


def test_snap_to_section_finds_the_axis_and_ignores_the_arm_beside_it():
    torso = rings((0.02, -0.01), 0.12, 0.8, 1.4)
    arm = rings((0.25, 0.0), 0.04, 0.9, 1.4)  # 9 cm from the torso's surface
    legs = [rings((x, 0.0), 0.06, 0.0, 0.78) for x in (-0.08, 0.12)]
    head = rings((0.02, -0.01), 0.08, 1.46, 1.7)  # the character is 1.7 m tall
    points = np.concatenate([torso, arm, head, *legs])
    names = ("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_L_UpperArm", "J_Bip_L_LowerArm")
    sk = Skeleton(names, np.array([-1, 0, 0, 2]), np.array([(0.05, 0.9, 0.02), (0.05, 1.1, 0.02), (0.27, 1.35, 0.03),
                                                             (0.27, 1.2, 0.03)]), ("body",) * 4)
    ed = RigEditor(Rig(sk))
    ed.snap_to_section(0, points)  # the root: across the bone to its first child (vertical)
    np.testing.assert_allclose(ed.skeleton.positions[0], [0.02, 0.9, -0.01], atol=1e-3)
    ed.undo()
    ed.snap_to_section(1, points)
    np.testing.assert_allclose(ed.skeleton.positions[1], [0.02, 1.1, -0.01], atol=1e-3)
    assert ed.undo_label() == "Snap J_Bip_C_Spine to its section"
    ed.snap_to_section(3, points)  # the arm joint snaps to the arm, not the torso beside it
    np.testing.assert_allclose(ed.skeleton.positions[3], [0.25, 1.2, 0.0], atol=1e-3)
    rev = ed.revision
    with pytest.raises(DriveValueError, match="no splats"):
        ed.snap_to_section(1, points + [5.0, 0.0, 0.0])
    assert ed.revision == rev


# ---------------------------------------------------------------------- springs
def test_spring_params_default_by_group_are_undoable_and_feed_the_spring_rig():
    ed = make_editor()
    assert ed.chain_root_of(27) == 25 and ed.chain_root_of(J("J_Bip_C_Head")) is None
    assert ed.spring_params(26) == default_params("hair") and ed.spring_overrides == {}
    soft = SpringParams(stiffness=0.2, drag=0.1)
    ed.set_spring_params(27, soft)
    assert ed.spring_overrides == {"J_Sec_Hair1_01": soft} and ed.spring_params(25) == soft
    assert not ed.skin_stale
    rig = SpringRig(ed.skeleton, ed.spring_overrides)
    assert rig._stiff.tolist() == [0.2, 0.2, 0.2]  # every joint of the chain takes the override
    ed.rename(25, "J_Sec_Hair9_01")
    assert ed.spring_overrides == {"J_Sec_Hair9_01": soft}
    ed.delete(25)  # the chain's next joint becomes its root and keeps the setting
    assert ed.spring_overrides == {"J_Sec_Hair1_02": soft}
    assert ed.rig.springs == ed.spring_overrides  # the rig carries them (rig files, animate, export)
    ed.undo()
    ed.undo()
    assert ed.undo() == "Spring settings of J_Sec_Hair1_01" and ed.spring_overrides == {}


def test_spring_settings_of_an_imported_rig_follow_edits_and_inert_entries_stay():
    sk = vroid_skeleton()
    stiff, inert = SpringParams(stiffness=3.0), SpringParams(drag=0.9)
    ed = RigEditor(Rig(sk, nearest_two_skin(sk), springs={"J_Sec_Hair1_01": stiff, "J_Bip_C_Head": inert}))
    assert ed.spring_params(27) == stiff
    new = ed.insert_in_bone(25)  # a hair joint between the head and the chain: the chain's new root
    assert ed.skeleton.groups[new] == "hair" and ed.chain_root_of(ed.skeleton.index("J_Sec_Hair1_03")) == new
    assert ed.spring_overrides == {ed.skeleton.names[new]: stiff, "J_Bip_C_Head": inert}
    ed.rename(J("J_Bip_C_Head"), "Head")
    assert ed.spring_overrides["Head"] == inert
    ed.set_group(new, "body")  # the old root starts the chain again, but the entry was the new root's
    assert ed.spring_overrides == {"Head": inert}


# ---------------------------------------------------------------------- AppState
def test_state_edits_bump_rig_revision_and_undo_reports_in_the_status():
    from drive_core.gaussians import Gaussians

    state = AppState()
    sk = vroid_skeleton()
    skin = nearest_two_skin(sk)
    n = len(skin)
    g = Gaussians.from_activated(skin.points, np.full((n, 3), 0.01), np.tile([1.0, 0, 0, 0], (n, 1)), np.full(n, 0.9),
                                 colors=np.full((n, 3), 0.5))
    state.open_document(Path("char.ply"), g)
    assert state.editor is None and state.skin_request() is None
    with pytest.raises(DriveValueError):
        state.edit("move", 1, (0, 1, 0))
    request = state.rig_request(10, 0)
    state.accept_predicted_rig(request, Rig(sk, skin))
    assert state.rig is state.editor.rig and state.skin_request() is None
    rev, skin_rev = state.rig_revision, state.skin_revision
    state.edit("move", J("J_Bip_L_Hand"), (0.7, 1.3, 0.0), mirror=True)
    assert state.rig_revision == rev + 1 and state.skin_revision == skin_rev  # joints moved, same weights
    assert state.status == "Move J_Bip_L_Hand and J_Bip_R_Hand" and state.rig is state.editor.rig
    gaussians, skeleton, asked = state.skin_request()
    assert gaussians is state.document.original and skeleton is state.editor.skeleton and asked == state.rig_revision
    state.edit("begin_drag", 1)
    state.edit("drag_to", (0.0, 1.05, 0.0))
    assert state.rig_revision == rev + 2 and state.skin_request() is None  # no reskin mid-drag
    state.edit("end_drag")
    assert not state.apply_skin(asked, nearest_two_skin(state.editor.skeleton))  # made before the drag: dropped
    assert state.undo() == "Move J_Bip_C_Spine" and state.status == "Undid Move J_Bip_C_Spine"
    assert state.rig_revision == rev + 3
    _, _, asked = state.skin_request()
    fresh = nearest_two_skin(state.editor.skeleton, seed=2)
    assert state.apply_skin(asked, fresh) and state.rig.skin is fresh and state.skin_request() is None
    assert state.skin_revision > skin_rev
    state.redo()
    assert state.status == "Redid Move J_Bip_C_Spine"
    with pytest.raises(DriveValueError, match="unknown rig edit"):
        state.edit("_commit", "x", None)
    # the file frame vs the viewport's: turning the document does not move the rig in the file
    state.rotate("Y", 90)
    np.testing.assert_allclose(state.to_studio([1.0, 0.0, 0.0]), [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(state.to_file(state.to_studio([0.3, 0.2, 0.1])), [0.3, 0.2, 0.1], atol=1e-12)
    before = state.rig_revision
    state.open_document(Path("other.ply"), g)
    assert state.editor is None and state.rig is None and state.rig_revision == before + 1


# ---------------------------------------------------------------------- re-skinning
def wait_for(job: ReskinJob, now: float = 1e9, timeout: float = 30.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        result = job.poll(now)
        if result is not None:
            return result
        time.sleep(0.01)
    raise AssertionError("reskin did not finish")


def test_reskin_waits_for_quiet_returns_revisions_and_reports_errors():
    sk = vroid_skeleton()
    calls = []
    gate = threading.Event()

    def fake_skin(gaussians, skeleton):
        calls.append(skeleton)
        if skeleton is bad:
            raise DriveValueError("the models are broken")
        gate.wait(10)
        return nearest_two_skin(skeleton, n=len(gaussians))

    bad = sk.transformed(np.eye(4))
    job = ReskinJob(fake_skin)
    g = np.zeros((300, 3))  # the fake needs only a length
    job.request(g, sk, 1, now=0.0)
    assert job.poll(0.1) is None and job.busy and not calls
    job.request(g, sk, 2, now=0.2)
    job.request(g, bad, 2, now=0.3)  # a revision already asked for is ignored (call it every frame)
    assert job.poll(0.2 + DEBOUNCE_S - 0.01) is None and not calls
    job.poll(0.2 + DEBOUNCE_S)
    deadline = time.time() + 10
    while not calls and time.time() < deadline:
        time.sleep(0.01)
    assert calls == [sk]
    job.request(g, sk, 3, now=1.0)  # while 2 runs
    gate.set()
    done = wait_for(job, now=1.0)  # too soon for 3 to start
    assert done.revision == 2 and done.error is None and done.skin.joint_index.shape == (300, 4)
    assert len(calls) == 1 and job.busy
    assert wait_for(job).revision == 3
    job.request(g, bad, 4, now=0.0)
    failed = wait_for(job)
    assert failed.revision == 4 and failed.skin is None and "broken" in failed.error and not job.busy
    job.shutdown()


def test_reskin_with_the_shipped_models_gives_valid_top4_rows():
    from drive_core.data.synthetic import generate_character
    from drive_core.render.offscreen import render_images
    from drive_core.render.views import canonical_cameras

    c = generate_character(0, n_splats=2000)
    # this thread renders first (as other tests and the CLI do): the model thread needs a GL context of its own
    assert render_images(c.gaussians, [canonical_cameras(32, 32)["front"]])[0][..., 3].max() > 0
    ed = RigEditor(Rig(c.skeleton, c.skin))
    ed.move(1, ed.skeleton.positions[1] + [0.0, 0.02, 0.0])
    job = ReskinJob()
    job.request(c.gaussians, ed.skeleton, 7, now=0.0)
    result = wait_for(job, timeout=600)
    assert result.error is None and result.revision == 7
    skin = result.skin
    assert skin.joint_index.shape == (2000, 4) and skin.joint_weight.shape == (2000, 4)
    np.testing.assert_allclose(skin.joint_weight.sum(axis=1), 1.0, atol=1e-4)
    assert skin.joint_index.min() >= 0 and skin.joint_index.max() < len(ed.skeleton)
    np.testing.assert_array_equal(skin.points, c.gaussians.means)
    ed.set_skin(skin)
    assert not ed.skin_stale
    job.shutdown()

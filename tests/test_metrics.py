"""Skeleton and skinning metrics on hand-computed cases, their properties, and `drive eval`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drive_core.cli import main
from drive_core.errors import DriveValueError
from drive_core.metrics import (JOINT_TOLERANCE, SKIN_MIN_WEIGHT, cd_b2b, character_height, evaluate_rigs,
                                filter_weights, match_joints, point_segment_distances, sample_bones, score_rigs,
                                skeleton_scores, skin_scores)
from drive_core.rig import Rig, SkinWeights, write_rig
from drive_core.skeleton import GROUPS, Skeleton

PROPERTY = settings(max_examples=60, deadline=None, database=None)


def chain(positions, parents=None, groups=None) -> Skeleton:
    """A skeleton with joints j0, j1, ...; by default a chain (each joint's parent is the one before)."""
    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    parents = list(range(-1, n - 1)) if parents is None else parents
    return Skeleton(tuple(f"j{i}" for i in range(n)), np.array(parents, dtype=np.int32).reshape(n), pos.reshape(n, 3),
                    tuple(groups or ("body",) * n))


#: An L: a vertical bone of length 1, then a horizontal one of length 0.5 along +X.
L_SHAPE = chain([[0, 0, 0], [0, 1, 0], [0.5, 1, 0]])


def shifted(sk: Skeleton, offset) -> Skeleton:
    return Skeleton(sk.names, sk.parents, sk.positions + np.asarray(offset, dtype=np.float32), sk.groups)


def assert_nan(*values):
    assert all(math.isnan(v) for v in values), values


# --- skeleton metrics, by hand ---------------------------------------------------------------

def test_identical_skeletons_score_perfectly():
    s = skeleton_scores(L_SHAPE, L_SHAPE, height=1.0)
    assert (s.iou, s.precision, s.recall, s.matches) == (1.0, 1.0, 1.0, 3)
    assert s.cd_j2j == 0 and s.cd_j2b == 0 and s.cd_b2b == 0


def test_point_segment_distance_closed_form():
    points = [[0, 0.5, 0], [3, 4, 0], [-1, -1, 0]]
    d = point_segment_distances(points, [[0, 0, 0], [2, 0, 0]], [[0, 1, 0], [2, 0, 0]])
    # to the vertical unit segment: beside it, beyond its top end, beyond its bottom end;
    # to the zero-length segment at (2, 0, 0): plain point distances
    np.testing.assert_allclose(d, [[0, math.hypot(2, 0.5)], [math.hypot(3, 3), math.hypot(1, 4)], [math.sqrt(2), math.hypot(3, 1)]])


def test_uniform_shift_along_x_on_the_l_shape():
    d = 1 / 128  # exact in float32, small next to the bones
    s = skeleton_scores(shifted(L_SHAPE, [d, 0, 0]), L_SHAPE, height=1.0)
    assert s.cd_j2j == pytest.approx(d, rel=1e-6)
    # shifted joints to the reference bones: d (beside the vertical), 0 (on the horizontal), d (past its end);
    # reference joints to the shifted bones: d, d, 0. Both means are 2d/3.
    assert s.cd_j2b == pytest.approx(2 * d / 3, rel=1e-6)
    assert s.iou == 1.0


def test_b2b_by_hand_on_the_l_shape():
    step = 1 / 256  # exact: the vertical bone gets 256 pieces, the horizontal one 128
    d = 2 * step
    pred = shifted(L_SHAPE, [d, 0, 0])
    assert len(sample_bones(L_SHAPE, step)) == 3 + 255 + 127
    # reference -> shifted: the 257 vertical samples are d away, the first horizontal interior
    # sample is `step` away, the rest lie on the shifted bone: sum 257 d + step.
    # shifted -> reference: vertical samples are d away except the top two (0 and step), the
    # horizontal ones overhang by step and d at the end: sum 255 d + step + step + d.
    there, back = 257 * d + step, 256 * d + 2 * step
    expected = (there + back) / 2 / 385
    assert cd_b2b(pred, L_SHAPE, step) == pytest.approx(expected, rel=1e-6)
    # skeleton_scores samples every 0.005 of the height and divides by it
    height = 2.0
    assert skeleton_scores(pred, L_SHAPE, height).cd_b2b == pytest.approx(cd_b2b(pred, L_SHAPE, 0.01) / height)


def test_shift_along_a_single_bone():
    bone = chain([[0, 0, 0], [0, 1, 0]])
    d = 0.01
    s = skeleton_scores(shifted(bone, [0, d, 0]), bone, height=2.0)
    assert s.cd_j2j == pytest.approx(d / 2, rel=1e-5)
    # one joint of each lies on the other's bone, the other is d past its end: means d/2
    assert s.cd_j2b == pytest.approx(d / 4, rel=1e-5)


def test_perpendicular_shift_gives_the_shift_everywhere():
    d = 0.004
    s = skeleton_scores(shifted(L_SHAPE, [0, 0, d]), L_SHAPE, height=1.0)
    assert (s.cd_j2j, s.cd_j2b, s.cd_b2b) == pytest.approx((d, d, d), rel=1e-5)


def test_a_joint_beyond_tolerance_is_unmatched():
    ref = chain([[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 2, 0]])
    height = 2.0
    moved = ref.positions.copy()
    moved[3, 2] += 0.1 * height  # well past 0.03 of the height
    s = skeleton_scores(Skeleton(ref.names, ref.parents, moved, ref.groups), ref, height)
    assert s.matches == 3
    assert (s.iou, s.precision, s.recall) == (0.75, 0.75, 0.75)
    near = ref.positions.copy()
    near[3, 2] += 0.029 * height  # just inside the default tolerance
    assert skeleton_scores(Skeleton(ref.names, ref.parents, near, ref.groups), ref, height).matches == 4
    assert skeleton_scores(Skeleton(ref.names, ref.parents, near, ref.groups), ref, height, tolerance=0.02).matches == 3
    extra = chain(np.concatenate([ref.positions, [[5, 5, 5]]]))
    s = skeleton_scores(extra, ref, height)
    assert (s.matches, s.iou, s.precision, s.recall) == (4, pytest.approx(8 / 9), 0.8, 1.0)


def test_matching_is_one_to_one():
    ref = chain([[0, 0, 0], [0, 1, 0]])
    pred = chain([[0.001, 0, 0], [-0.001, 0, 0]])  # both beside the first reference joint
    s = skeleton_scores(pred, ref, height=1.0)
    assert s.matches == 1 and s.iou == 0.5 and s.precision == 0.5 and s.recall == 0.5


def test_matching_maximises_pairs_within_tolerance():
    # least total distance pairs p0-r0 (0) and p1-r1 (0.05, too far): one match; the other
    # assignment (0.029 + 0.029) has both pairs within the 0.03 tolerance.
    r = 0.029
    half = math.asin(0.025 / r)  # |p1 - r1| = 2 r sin(half) = 0.05
    p1 = [r * math.cos(half), r * math.sin(half), 0]
    r1 = [r * math.cos(half), -r * math.sin(half), 0]
    rows, cols = match_joints(np.array([[0, 0, 0], p1]), np.array([[0, 0, 0], r1]), 0.03)
    assert sorted(zip(rows.tolist(), cols.tolist())) == [(0, 1), (1, 0)]


def test_single_joint_skeletons_have_no_bones_but_still_score():
    a, b = chain([[0, 0, 0]]), chain([[0, 0.01, 0]])
    s = skeleton_scores(a, b, height=1.0)
    assert (s.cd_j2j, s.cd_j2b, s.cd_b2b) == pytest.approx((0.01, 0.01, 0.01), rel=1e-5)
    assert s.iou == 1.0
    # against a bone the single joint lies on: it is 0 from the bone, the bone's far joint is 1 from it
    s = skeleton_scores(a, chain([[0, -1, 0], [0, 1, 0]]), height=2.0)
    assert s.cd_j2b == pytest.approx((0 + 1) / 2 / 2)


def test_empty_sets_follow_the_nan_rule():
    empty = chain(np.zeros((0, 3)))
    s = skeleton_scores(L_SHAPE, empty, height=1.0)
    assert (s.iou, s.precision, s.matches) == (0.0, 0.0, 0)
    assert_nan(s.recall, s.cd_j2j, s.cd_j2b, s.cd_b2b)
    s = skeleton_scores(empty, L_SHAPE, height=1.0)
    assert (s.iou, s.recall) == (0.0, 0.0)
    assert_nan(s.precision, s.cd_j2j)
    s = skeleton_scores(empty, empty, height=1.0)
    assert_nan(s.iou, s.precision, s.recall, s.cd_j2j, s.cd_j2b, s.cd_b2b)


def test_bad_height_or_tolerance_is_refused():
    with pytest.raises(DriveValueError):
        skeleton_scores(L_SHAPE, L_SHAPE, height=0.0)
    with pytest.raises(DriveValueError):
        skeleton_scores(L_SHAPE, L_SHAPE, height=1.0, tolerance=-0.1)


# --- body / secondary split and heights ----------------------------------------------------------

def character(hair_offset=(0.0, 0.0, 0.0), body_offset=(0.0, 0.0, 0.0)) -> Skeleton:
    """Four body joints (hips, spine, head, foot) and a two-joint hair strand under the head."""
    body = np.array([[0, 1, 0], [0, 1.3, 0], [0, 1.6, 0], [0.1, 0.0, 0]]) + body_offset
    hair = np.array([[0, 1.6, -0.1], [0, 1.3, -0.15]]) + hair_offset
    return Skeleton(("hips", "spine", "head", "foot", "hair0", "hair1"), np.array([-1, 0, 1, 0, 2, 4]),
                    np.concatenate([body, hair]), ("body",) * 4 + ("hair",) * 2)


def test_body_and_all_are_reported_separately():
    scores = evaluate_rigs(Rig(character(hair_offset=(0.2, 0, 0))), Rig(character()), height=1.6)
    assert scores["body"]["iou"] == 1.0 and scores["body"]["cd_j2j"] == 0
    assert scores["body"]["ref_joints"] == 4
    assert scores["all"]["matches"] == 4 and scores["all"]["iou"] == pytest.approx(4 / 6)
    assert scores["secondary"]["matches"] == 0 and scores["secondary"]["iou"] == 0
    assert scores["secondary"]["cd_j2j"] == pytest.approx(0.2 / 1.6, rel=1e-5)
    assert scores["height_source"] == "argument" and scores["tolerance"] == JOINT_TOLERANCE


def test_subsets_keep_the_bones_within_them():
    # The hair strand alone is one bone; moving the body leaves secondary figures untouched.
    scores = evaluate_rigs(Rig(character(body_offset=(0, 0, 0.3))), Rig(character()), height=1.6)
    assert scores["secondary"]["cd_b2b"] == 0 and scores["secondary"]["iou"] == 1
    assert scores["body"]["cd_j2j"] == pytest.approx(0.3 / 1.6, rel=1e-5)


def test_a_reference_without_secondary_joints():
    body_only = character().subset(character().group_mask("body"))[0]
    scores = evaluate_rigs(Rig(character()), Rig(body_only), height=1.6)
    assert scores["secondary"]["iou"] == 0 and scores["secondary"]["precision"] == 0
    assert_nan(scores["secondary"]["recall"], scores["secondary"]["cd_j2b"])
    assert scores["body"]["iou"] == 1


def test_height_comes_from_the_reference_points_else_its_joints():
    sk = character()
    assert character_height(Rig(sk)) == (pytest.approx(1.6), "reference joints")
    points = np.array([[0, -0.05, 0], [0, 1.7, 0]], dtype=np.float32)
    skin = SkinWeights(points, np.zeros((2, 4), np.int32), np.array([[1, 0, 0, 0]] * 2, np.float32))
    assert character_height(Rig(sk, skin)) == (pytest.approx(1.75), "reference points")
    assert score_rigs(Rig(sk), Rig(sk, skin)).height == pytest.approx(1.75)
    with pytest.raises(DriveValueError, match="height"):
        character_height(Rig(chain([[0, 0, 0]])))


# --- skinning -----------------------------------------------------------------------------

def test_skin_scores_by_hand():
    ref = np.array([[1, 0, 0], [0.5, 0.5, 0], [0, 0, 1]])
    pred = np.array([[0.7, 0.2, 0.1],   # 0.1 < 0.15 * 0.7: dropped -> (7/9, 2/9, 0)
                     [0.5, 0.5, 0.0],   # kept as is
                     [0.05, 0, 0.95]])  # 0.05 < 0.1425: dropped -> (0, 0, 1)
    s = skin_scores(pred, ref)
    # predicted non-zero pairs: 2 + 2 + 1 = 5; reference: 1 + 2 + 1 = 4; both: 1 + 2 + 1 = 4
    assert (s.precision, s.recall, s.points) == (0.8, 1.0, 3)
    # L1 per point: |7/9 - 1| + 2/9 = 4/9, then 0 and 0
    assert s.l1 == pytest.approx(4 / 27)


def test_filter_thresholds():
    # relative threshold: 0.15 * 0.6 = 0.09
    np.testing.assert_allclose(filter_weights([[0.6, 0.089, 0.311]]), [[0.6 / 0.911, 0, 0.311 / 0.911]])
    assert (filter_weights([[0.6, 0.091, 0.309]]) > 0).all()
    # absolute threshold, where the relative one (0.15 * 0.005 = 0.00075) would keep both
    w = filter_weights([[0.005, 0.0009, SKIN_MIN_WEIGHT]])
    np.testing.assert_allclose(w, [[0.005 / 0.006, 0, 0.001 / 0.006]])
    assert (filter_weights(np.zeros((2, 3))) == 0).all()


def test_reference_weights_are_not_filtered():
    ref = np.array([[0.9, 0.1]])  # 0.1 < 0.15 * 0.9, but the reference keeps it
    s = skin_scores(ref, ref)
    assert s.precision == 1.0 and s.recall == 0.5 and s.l1 == pytest.approx(0.2)


def skinned(sk: Skeleton, weights: np.ndarray, seed=0) -> Rig:
    """A rig skinning random points whose +Y extent is 0 to 1.6 (with two points or more)."""
    points = np.random.default_rng(seed).uniform(0, 1.6, size=(len(weights), 3))
    points[:2, 1] = 0.0, 1.6
    return Rig(sk, SkinWeights.from_dense(points, weights))


def test_rig_skinning_matches_joints_by_name():
    sk = character()
    w = np.random.default_rng(1).dirichlet(np.ones(len(sk)) * 0.3, size=40)
    reordered = Skeleton.from_parent_names(
        [sk.names[i] for i in (4, 5, 0, 1, 2, 3)], ["head", "hair0", None, "hips", "spine", "hips"],
        sk.positions[[4, 5, 0, 1, 2, 3]], [sk.groups[i] for i in (4, 5, 0, 1, 2, 3)])
    column = [reordered.index(n) for n in sk.names]
    w_reordered = np.zeros_like(w)
    w_reordered[:, column] = w
    same = score_rigs(skinned(reordered, w_reordered), skinned(sk, w))
    direct = skin_scores(skinned(sk, w).skin.dense(len(sk)), skinned(sk, w).skin.dense(len(sk)))
    assert same.skin == direct and same.skin_note == ""


def test_rig_skinning_is_skipped_with_a_reason():
    sk = character()
    w = np.eye(len(sk))[np.arange(12) % len(sk)]
    assert "no skin" in score_rigs(Rig(sk), skinned(sk, w)).skin_note
    assert "12" in score_rigs(skinned(sk, w[:6]), skinned(sk, w)).skin_note
    other = chain(sk.positions)
    note = score_rigs(skinned(other, w), skinned(sk, w)).skin_note
    assert "joints" in note and score_rigs(skinned(other, w), skinned(sk, w)).skin is None


# --- properties ---------------------------------------------------------------------------

@st.composite
def skeletons(draw, min_joints=1):
    n = draw(st.integers(min_joints, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    parents = [-1] + [int(rng.integers(-1, i)) for i in range(1, n)]
    groups = tuple(rng.choice(GROUPS, size=n))
    return Skeleton(tuple(f"j{i}" for i in range(n)), np.array(parents), rng.uniform(-1, 1, (n, 3)), groups)


FIGURES = ("iou", "cd_j2j", "cd_j2b", "cd_b2b", "matches")


@PROPERTY
@given(skeletons(), skeletons(), st.floats(0.5, 3.0), st.floats(0.01, 0.5))
def test_skeleton_figures_are_symmetric_and_bounded(a, b, height, tolerance):
    ab, ba = skeleton_scores(a, b, height, tolerance), skeleton_scores(b, a, height, tolerance)
    for name in FIGURES:
        assert getattr(ab, name) == pytest.approx(getattr(ba, name), abs=1e-12)
    assert ab.precision == ba.recall and ab.recall == ba.precision
    assert 0 <= ab.iou <= 1 and 0 <= ab.precision <= 1 and 0 <= ab.recall <= 1
    assert min(ab.cd_j2j, ab.cd_j2b, ab.cd_b2b) >= 0
    # bones are at least as close as joints: a joint lies on its own skeleton's segments
    assert ab.cd_j2b <= ab.cd_j2j + 1e-12


@PROPERTY
@given(skeletons(), skeletons(), st.data())
def test_skeleton_figures_ignore_joint_order_and_scale(a, b, data):
    order = data.draw(st.permutations(range(len(a))))
    names = [a.names[i] for i in order]
    parents = [a.names[a.parents[i]] if a.parents[i] >= 0 else None for i in order]
    shuffled = Skeleton.from_parent_names(names, parents, a.positions[list(order)], [a.groups[i] for i in order])
    base = skeleton_scores(a, b, 1.5)
    again = skeleton_scores(shuffled, b, 1.5)
    for name in FIGURES:
        assert getattr(again, name) == pytest.approx(getattr(base, name), rel=1e-6)
    k = data.draw(st.sampled_from([0.25, 2.0, 8.0]))  # powers of two: sampling is identical
    scaled = skeleton_scores(a.transformed(np.diag([k, k, k, 1])),
                             b.transformed(np.diag([k, k, k, 1])), 1.5 * k)
    for name in FIGURES:
        assert getattr(scaled, name) == pytest.approx(getattr(base, name), rel=1e-5, abs=1e-9)


@PROPERTY
@given(st.integers(1, 20), st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_skin_figures_are_bounded_and_filtering_is_idempotent(n, j, seed):
    rng = np.random.default_rng(seed)
    pred, ref = rng.dirichlet(np.ones(j) * 0.5, size=n), rng.dirichlet(np.ones(j) * 0.5, size=n)
    s = skin_scores(pred, ref)
    assert 0 <= s.precision <= 1 and 0 <= s.recall <= 1 and 0 <= s.l1 <= 2 + 1e-12
    once = filter_weights(pred)
    np.testing.assert_allclose(filter_weights(once), once)
    np.testing.assert_allclose(once.sum(axis=1), 1)
    assert skin_scores(once, once).l1 == pytest.approx(0, abs=1e-12)


# --- drive eval -------------------------------------------------------------------------------

def write_pair(pred_dir, ref_dir, name, pred: Rig, ref: Rig):
    write_rig(pred_dir / f"{name}.rig.json", pred)
    write_rig(ref_dir / f"{name}.rig.json", ref)


def test_eval_a_file_pair(tmp_path, capsys):
    sk = character()
    w = np.random.default_rng(2).dirichlet(np.ones(len(sk)), size=30)
    pred, ref = tmp_path / "pred.rig.json", tmp_path / "ref.rig.json"
    write_rig(pred, skinned(character(hair_offset=(0.2, 0, 0)), w))
    write_rig(ref, skinned(sk, w))
    out = tmp_path / "scores.json"
    assert main(["eval", str(pred), str(ref), "--json", str(out), "--height", "1.6"]) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    assert "body" in lines[1] and "all" in lines[1] and "skin" in lines[1]
    assert lines[2].split() == ["name"] + ["IoU", "P", "R", "J2J", "J2B", "B2B"] * 2 + ["P", "R", "L1"]
    row = lines[3].split()
    assert row[0] == "pred" and row[1:4] == ["100.00"] * 3 and row[7] == "66.67"
    assert lines[4].split()[0] == "mean" and f"wrote {out}" in printed
    doc = json.loads(out.read_text())
    (pair,) = doc["pairs"]
    assert pair["name"] == "pred" and pair["all"]["matches"] == 4 and pair["height"] == 1.6
    assert pair["skin"]["points"] == 30 and doc["mean"]["skin_pairs"] == 1
    assert doc["mean"]["all"]["iou"] == pytest.approx(4 / 6)
    assert doc["missing_in_pred"] == [] and doc["missing_in_ref"] == []


def test_eval_folders_pairs_by_name_and_reports_missing_files(tmp_path, capsys):
    pred_dir, ref_dir = tmp_path / "pred", tmp_path / "ref"
    pred_dir.mkdir(), ref_dir.mkdir()
    sk = character()
    w = np.eye(len(sk))[np.arange(20) % len(sk)]
    write_pair(pred_dir, ref_dir, "alice", Rig(sk), Rig(sk))
    write_pair(pred_dir, ref_dir, "bob", skinned(character(body_offset=(0, 0, 0.16)), w[:10]), skinned(sk, w))
    write_rig(pred_dir / "carol.rig.json", Rig(sk))
    write_rig(ref_dir / "dave.rig.json", Rig(sk))
    out = tmp_path / "deep" / "scores.json"
    assert main(["eval", str(pred_dir), str(ref_dir), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert [line.split()[0] for line in printed.splitlines()[3:6]] == ["alice", "bob", "mean"]
    assert f"missing in {pred_dir} (1): dave.rig.json" in printed
    assert f"missing in {ref_dir} (1): carol.rig.json" in printed
    assert "bob: skinning not scored: the prediction skins 10 points, the reference 20" in printed
    assert "alice: skinning not scored: the reference has no skin" in printed
    doc = json.loads(out.read_text())
    assert [p["name"] for p in doc["pairs"]] == ["alice", "bob"]
    assert doc["missing_in_pred"] == ["dave.rig.json"] and doc["missing_in_ref"] == ["carol.rig.json"]
    alice, bob = doc["pairs"]
    assert alice["skin"] is None and alice["height_source"] == "reference joints"
    assert alice["secondary"]["cd_b2b"] == 0
    assert bob["body"]["cd_j2j"] == pytest.approx(0.1, rel=1e-4)  # 0.16 of a 1.6 height
    assert doc["mean"]["body"]["cd_j2j"] == pytest.approx(0.05, rel=1e-4)
    assert doc["mean"]["skin"]["l1"] is None and doc["mean"]["skin_pairs"] == 0


def test_eval_refuses_mixed_or_missing_inputs(tmp_path, capsys):
    rig = tmp_path / "a.rig.json"
    write_rig(rig, Rig(character()))
    (tmp_path / "empty").mkdir()
    assert main(["eval", str(rig), str(tmp_path / "empty")]) == 2
    assert "two rig files or two folders" in capsys.readouterr().err
    assert main(["eval", str(rig), str(tmp_path / "nope.rig.json")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["eval", str(tmp_path), str(tmp_path / "empty")]) == 2
    assert "no rig files" in capsys.readouterr().err
    assert main(["eval", str(rig), str(rig), "--tolerance", "0"]) == 2
    assert "tolerance" in capsys.readouterr().err

"""The shipped rigger end to end: `Rigger.from_pretrained()`, `drive rig`, `drive skin`, on an
unseen synthetic character in several file frames, a mesh, and a shape that is not humanoid."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drive_core.cli import main
from drive_core.data.synthetic import T_POSE, SyntheticConfig, generate_character
from drive_core.gaussians import Gaussians
from drive_core.io import save_gaussians
from drive_core.metrics import skeleton_scores
from drive_core.rig import Rig, read_rig, write_rig
from drive_core.rigging.rigger import Rigger
from drive_core.skeleton import BODY_JOINTS

# An unseen character: the dataset's seeds come from seed 0's generator, this one is fixed here.
CHARACTER_SEED = 424242


@pytest.fixture(scope="module")
def rigger() -> Rigger:
    return Rigger.from_pretrained(threads=2)


@pytest.fixture(scope="module")
def character():
    return generate_character(CHARACTER_SEED, n_splats=20_000, config=T_POSE)


@pytest.fixture(scope="module")
def upright(rigger, character):
    return rigger.rig(character.gaussians)


def _body(skeleton):
    return np.stack([skeleton.positions[skeleton.index(n)] for n in BODY_JOINTS])


def _height(character) -> float:
    y = character.gaussians.means[:, 1]
    return float(y.max() - y.min())


def test_rig_finds_the_body_and_skins_every_gaussian(upright, character):
    rig = upright.rig
    assert set(BODY_JOINTS) <= set(rig.skeleton.names)
    body_ref, _ = character.skeleton.subset(character.skeleton.group_mask("body"))
    body_pred, _ = rig.skeleton.subset(rig.skeleton.group_mask("body"))
    scores = skeleton_scores(body_pred, body_ref, _height(character))
    assert scores.cd_j2j < 0.03, scores
    assert scores.iou > 0.6, scores
    assert len(rig.skin) == len(character.gaussians)
    np.testing.assert_allclose(rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)
    assert rig.skin.joint_index.max() < len(rig.skeleton)
    assert not upright.warnings
    # a character with hair and clothing gets secondary joints, each in a named group
    assert {"hair", "cloth"} & set(rig.skeleton.groups)


ROTATIONS = {
    "z_up": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),      # Blender: +Z up, facing -Y
    "vrm0": np.diag([-1.0, 1.0, -1.0]),                            # facing -Z
    "upside_down_away": np.diag([1.0, -1.0, -1.0]),                # -Y up, facing -Z
}


@pytest.mark.parametrize("name", sorted(ROTATIONS))
def test_rig_is_in_the_input_frame_whatever_its_axes(rigger, upright, character, name):
    """A rotated, scaled, moved copy gets the same joints, mapped into its own frame, with the
    character's left hand still on its left."""
    m = np.eye(4)
    m[:3, :3] = ROTATIONS[name] * 0.37
    m[:3, 3] = (2.0, -1.0, 5.0)
    moved = rigger.rig(character.gaussians.transformed(m))
    back = _body(moved.rig.skeleton.transformed(np.linalg.inv(m)))
    error = np.linalg.norm(back - _body(upright.rig.skeleton), axis=1) / _height(character)
    assert float(np.median(error)) < 0.01 and float(error.max()) < 0.05, error
    left = _body(upright.rig.skeleton)[BODY_JOINTS.index("J_Bip_L_Hand")]
    right = _body(upright.rig.skeleton)[BODY_JOINTS.index("J_Bip_R_Hand")]
    assert left[0] > right[0]  # +X is the character's left
    np.testing.assert_allclose(moved.rotation @ ROTATIONS[name], np.eye(3), atol=1e-9)


def test_axis_flags_override_detection(rigger, character):
    m = np.eye(4)
    m[:3, :3] = ROTATIONS["z_up"]
    result = rigger.rig(character.gaussians.transformed(m), up="+Z", facing="-Y")
    assert result.orientation_confidence == 1.0
    np.testing.assert_allclose(result.rotation @ ROTATIONS["z_up"], np.eye(3), atol=1e-9)


def test_a_shape_that_is_not_humanoid_still_gets_a_rig_and_a_warning(rigger):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(6000, 3))
    means = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
    n = len(means)
    ball = Gaussians(means, np.full((n, 3), -4.0, np.float32), np.tile([1.0, 0, 0, 0], (n, 1)).astype(np.float32),
                     np.full(n, 3.0, np.float32), np.full((n, 1, 3), 0.3, np.float32))
    result = rigger.rig(ball)
    assert len(result.rig.skeleton) >= 25 and len(result.rig.skin) == n
    assert result.warnings and "humanoid" in " ".join(result.warnings)


def test_rig_and_skin_commands(tmp_path, character, capsys):
    ply = tmp_path / "char.ply"
    save_gaussians(ply, character.gaussians)
    assert main(["rig", str(ply), "--steps", "5"]) == 0
    report = json.loads(capsys.readouterr().out)
    rig = read_rig(tmp_path / "char.rig.json")
    assert report["joints"] == len(rig.skeleton) and len(rig.skin) == len(character.gaussians)
    np.testing.assert_allclose(rig.skin.points, character.gaussians.means, atol=1e-6)

    # skinning only, for the character's own skeleton in its own joint order
    skel = tmp_path / "skel.rig.json"
    write_rig(skel, Rig(character.skeleton))
    out = tmp_path / "skinned.rig.json"
    assert main(["skin", str(ply), "--skeleton", str(skel), "-o", str(out)]) == 0
    skinned = read_rig(out)
    assert skinned.skeleton.names == character.skeleton.names
    learned = skinned.skin.dense(len(character.skeleton))
    truth = character.skin.dense(len(character.skeleton))
    l1 = float(np.abs(learned - truth).sum(axis=1).mean())
    assert l1 < 0.6, l1


def test_regression_joints_rig_the_character_too(tmp_path, character, capsys):
    """`drive rig --joints regression` rigs with the shipped regression baselines: the body is
    found as well as GSDiff finds it, and the rig has hair or cloth joints."""
    ply = tmp_path / "char.ply"
    save_gaussians(ply, character.gaussians)
    out = tmp_path / "regression.rig.json"
    assert main(["rig", str(ply), "--joints", "regression", "-o", str(out)]) == 0
    rig = read_rig(out)
    body_ref, _ = character.skeleton.subset(character.skeleton.group_mask("body"))
    body_pred, _ = rig.skeleton.subset(rig.skeleton.group_mask("body"))
    scores = skeleton_scores(body_pred, body_ref, _height(character))
    assert scores.cd_j2j < 0.03 and scores.iou > 0.6, scores
    assert {"hair", "cloth"} & set(rig.skeleton.groups) and len(rig.skin) == len(character.gaussians)
    with pytest.raises(Exception, match="unknown joint predictor"):
        Rigger.from_pretrained(joints="mixed")


def test_mesh_input_skins_its_vertices_in_file_order(tmp_path, character, capsys):
    import trimesh

    used = np.unique(character.mesh_faces)
    remap = np.full(len(character.mesh_vertices), -1)
    remap[used] = np.arange(len(used))
    path = tmp_path / "body.obj"
    trimesh.Trimesh(character.mesh_vertices[used], remap[character.mesh_faces], process=False).export(path)
    assert main(["rig", str(path), "-o", str(tmp_path / "body.rig.json")]) == 0
    rig = read_rig(tmp_path / "body.rig.json")
    vertices = trimesh.load(path, process=False).vertices
    np.testing.assert_allclose(rig.skin.points, vertices, atol=1e-5)


def test_bad_inputs_are_named(tmp_path, capsys):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
    assert main(["rig", str(bad)]) == 2
    assert "broken.ply" in capsys.readouterr().err
    assert main(["rig", str(bad), "--steps", "0"]) == 2
    assert main(["rig", str(bad), "--facing", "+Z"]) == 2


def test_body_joints_outside_the_character_are_pulled_in(rigger):
    """Arms hanging at the sides: with the pull (the default) at least as many core body joints
    are inside the character as without it (the cylinder cases of tests/test_refine.py check
    where a pulled joint goes)."""
    from drive_core.rigging.refine import inside_mask
    from drive_core.skeleton import CORE_BODY_JOINTS

    g = generate_character(CHARACTER_SEED + 1, n_splats=20_000, config=SyntheticConfig(arm_drop=(80.0, 80.0))).gaussians
    pulled = rigger.rig(g, up="+Y", facing="+Z").rig.skeleton
    rigger.pull_inside = False
    try:
        raw = rigger.rig(g, up="+Y", facing="+Z").rig.skeleton
    finally:
        rigger.pull_inside = True
    means = g.means[g.opacities >= 0.1]
    height = float(g.means[:, 1].max() - g.means[:, 1].min())
    before, after = (np.stack([sk.positions[sk.index(n)] for n in CORE_BODY_JOINTS]) for sk in (raw, pulled))
    assert inside_mask(after, means, height).sum() >= inside_mask(before, means, height).sum()


def _rig_bytes(folder) -> tuple[bytes, bytes]:
    return (folder / "c.rig.json").read_bytes(), (folder / "c.rig.npz").read_bytes()


def test_the_same_file_and_seed_give_the_same_rig_bytes(tmp_path, capsys):
    """Ties in the views' depth order, 16-bit depth keys written by GPU threads in any order,
    once made two runs' secondary joints differ: the rigger's CPU sort orders them by splat."""
    src = tmp_path / "c.ply"
    save_gaussians(src, generate_character(CHARACTER_SEED, n_splats=6_000, config=T_POSE).gaussians)
    outs = []
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        assert main(["rig", str(src), "-o", str(tmp_path / run / "c.rig.json")]) == 0
        outs.append(_rig_bytes(tmp_path / run))
    capsys.readouterr()
    assert outs[0] == outs[1]


@pytest.mark.slow
def test_the_same_rig_bytes_from_two_processes(tmp_path):
    import subprocess
    import sys

    src = tmp_path / "c.ply"
    save_gaussians(src, generate_character(CHARACTER_SEED, n_splats=100_000, config=T_POSE).gaussians)
    outs = []
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        subprocess.run([sys.executable, "-m", "drive_core.cli", "rig", str(src), "-o", str(tmp_path / run / "c.rig.json")],
                       check=True, capture_output=True)
        outs.append(_rig_bytes(tmp_path / run))
    assert outs[0] == outs[1]


def test_an_up_the_body_model_cannot_fit_loses_to_the_runner_up(rigger, character):
    """Classifier probabilities that favour upside down (0.7) over upright (0.3) on an upright
    character: the body model's joints fit inside upright and not upside down, so the check
    turns the call round; with the runner-up below UP_CHECK_SHARE the classifier is kept."""
    from drive_core.rigging import rigger as rigger_module
    from drive_core.rigging.orientation import CUBE_ROTATIONS, rotation_axes

    g = character.gaussians
    flipped = next(k for k in range(24) if rotation_axes(k) == ("-Y", "+Z"))
    assert rigger.body_inside(g, np.eye(3)) > rigger.body_inside(g, CUBE_ROTATIONS[flipped].T) + 0.3
    for upright_share, expected in ((0.3, 0), (0.5 * rigger_module.UP_CHECK_SHARE, flipped)):
        probs = np.zeros(24)
        probs[0], probs[flipped] = upright_share, 1.0 - upright_share
        rotation, confidence, _ = rigger._checked_up(g, probs)
        np.testing.assert_allclose(rotation, CUBE_ROTATIONS[expected].T, atol=1e-12)
        assert confidence == pytest.approx(probs[expected])


def test_a_skeleton_without_humanoid_names_is_skinned_by_distance(rigger, character):
    """`skin` with a skeleton that names no body joint (an animal's) gives S_init's rows in the
    canonical frame; the same joints under their humanoid names get the learned model's."""
    from drive_core.rigging.skinning import distance_skin
    from drive_core.skeleton import Skeleton
    import torch

    g, sk = character.gaussians, character.skeleton
    nameless = Skeleton(tuple(f"bone{i}" for i in range(len(sk))), sk.parents, sk.positions, ("body",) * len(sk))
    pts = g.means[::50]
    skin = rigger.skin(g, nameless, skin_points=pts, up="+Y", facing="+Z")
    to_canonical = rigger.canonical_transform(g, "+Y", "+Z")[0]
    canonical = lambda p: torch.from_numpy((p.astype(np.float64) @ to_canonical[:3, :3].T + to_canonical[:3, 3]).astype(np.float32))
    index, weight = distance_skin(canonical(pts), canonical(nameless.positions), torch.from_numpy(sk.parents.astype(np.int64)))
    np.testing.assert_array_equal(skin.joint_index, index)
    np.testing.assert_allclose(skin.joint_weight, weight, atol=1e-6)
    learned = rigger.skin(g, sk, skin_points=pts, up="+Y", facing="+Z")
    assert np.abs(learned.joint_weight - weight).max() > 0.1


def test_the_up_check_draw_is_reused_and_changes_nothing(rigger, character, monkeypatch):
    """With the up check forced on (UP_CHECK_SHARE 0), the rig reuses the check's views, encodings
    and body draw: its joints and weights are those of a rig given the same axes, which draws
    everything afresh. The upright character's first rotation has almost all of its joints
    inside, so the runner-up (which could not win by UP_CHECK_MARGIN) is not run."""
    from drive_core.rigging import rigger as rigger_module

    calls = []
    body_inside = rigger_module.Rigger._body_inside
    monkeypatch.setattr(rigger_module, "UP_CHECK_SHARE", 0.0)
    monkeypatch.setattr(rigger_module.Rigger, "_body_inside",
                        lambda self, g, rotation, centre="bounds": calls.append(rotation)
                        or body_inside(self, g, rotation, centre))
    checked = rigger.rig(character.gaussians)
    assert len(calls) == 1 and rigger.body_inside(character.gaussians, calls[0]) + rigger_module.UP_CHECK_MARGIN >= 1.0
    fresh = rigger.rig(character.gaussians, up="+Y", facing="+Z")
    np.testing.assert_allclose(checked.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(checked.rig.skeleton.positions, fresh.rig.skeleton.positions)
    np.testing.assert_array_equal(checked.rig.skin.joint_index, fresh.rig.skin.joint_index)
    np.testing.assert_array_equal(checked.rig.skin.joint_weight, fresh.rig.skin.joint_weight)
    skin = rigger.skin(character.gaussians, fresh.rig.skeleton)
    np.testing.assert_array_equal(skin.joint_weight, fresh.rig.skin.joint_weight)


def _with_staff(character) -> Gaussians:
    """The character holding a staff as long as it is tall in its right hand, pointing forward (+Z)
    three quarters of it: the bounds' centre lies in front of the body."""
    from drive_core.data.props import with_staff

    hand = character.skeleton.positions[character.skeleton.index("J_Bip_R_Hand")]
    h = _height(character)
    return with_staff(character.gaussians, hand, np.array([0.0, 0.0, 1.0]), h, 0.012 * h, np.random.default_rng(0))


def test_a_character_holding_a_long_staff_is_framed_on_its_body(rigger, character):
    """A staff held forward stretches the bounds past the body (their centre 0.24 of the height
    in front of the splats' median): in the usual frame the body model draws the body beside the
    splats (no core joint inside); the rigger then frames the character on the median, with the
    axes detected or given, and the body joints come within 8% of the height of the truth, all
    inside the character."""
    from drive_core.evaluation.real import joint_figures

    held = _with_staff(character)
    assert held.centre_shift() > 0.2
    assert rigger.body_inside(held, np.eye(3)) < 0.2
    for axes in ({}, {"up": "+Y", "facing": "+Z"}):
        result = rigger.rig(held, skin_points=held.means[:1], **axes)
        figures = joint_figures(result.rig.skeleton, character.skeleton, character.gaussians.means,
                                _height(character), 0.03)
        assert figures["body_mje"] < 0.08 and figures["inside"] == 1.0
        np.testing.assert_allclose(result.rotation, np.eye(3), atol=1e-12)
    median_frame = held.canonical_frame(centre="median").matrix
    np.testing.assert_allclose(rigger.canonical_transform(held, "+Y", "+Z")[0], median_frame, atol=1e-9)

"""The rigger on real rigged characters (drive_core.evaluation.real, `drive eval --real`, `--rigged`):
the inside test, the mean joint error and 24-turn counters, the template floor, and the category
grouping and JSON report of a tiny set laid out like data/real."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from conftest import shared_file
from drive_core.axes import axes_rotation
from drive_core.cli import main
from drive_core.data.synthetic import T_POSE, generate_character
from drive_core.evaluation import real
from drive_core.rigging import refine
from drive_core.gaussians import Gaussians
from drive_core.io.gltf_export import write_rigged_glb
from drive_core.metrics import character_height
from drive_core.rig import Rig
from drive_core.skeleton import BODY_JOINTS, Skeleton
from skinned_gltf_builder import build, write_glb


def _cloud(points: np.ndarray) -> Gaussians:
    n = len(points)
    return Gaussians.from_activated(points.astype(np.float32), np.full((n, 3), 0.01, np.float32),
                                    np.tile(np.array([1, 0, 0, 0], np.float32), (n, 1)), np.full(n, 0.9, np.float32),
                                    colors=np.full((n, 3), 0.5, np.float32))


def _cylinder(radius: float, height: float, n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) points on the side and the two caps of an upright cylinder standing on y = 0."""
    rng = np.random.default_rng(seed)
    side = n * 2 // 3
    a = rng.uniform(0, 2 * np.pi, n)
    r = np.where(np.arange(n) < side, radius, radius * np.sqrt(rng.uniform(0, 1, n)))
    y = np.where(np.arange(n) < side, rng.uniform(0, height, n), np.where(np.arange(n) % 2, 0.0, height))
    return np.stack([r * np.cos(a), y, r * np.sin(a)], axis=1)


def test_ray_directions_are_the_axes_and_the_cube_corners():
    d = refine.ray_directions()
    assert d.shape == (14, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert np.allclose(np.abs(d[6:]), 1 / np.sqrt(3))


def test_inside_a_sampled_cylinder_and_not_10_cm_outside_it():
    height = 1.7
    points = _cylinder(0.15, height, 60_000)
    centre, outside = np.array([0.0, 0.85, 0.0]), np.array([0.25, 0.85, 0.0])  # 10 cm beyond the 15 cm radius
    assert refine.inside_mask(np.stack([centre, outside]), points, height).tolist() == [True, False]
    hits = refine.ray_hits(centre, points, refine.INSIDE_RADIUS * height, refine.INSIDE_REACH * height)
    assert hits.sum() == 12 and not hits[1] and not hits[4]  # up and down run along the axis, past 0.25 H
    # a joint inside a thin limb (a long horizontal tube) is inside too: only its two axis rays miss
    tube = _cylinder(0.04, 1.0, 30_000)[:, [1, 0, 2]] + [-0.5, 1.0, 0.0]
    assert refine.inside_mask(np.array([[0.0, 1.0, 0.0]]), tube, height).tolist() == [True]
    assert refine.inside_mask(np.zeros((1, 3)), np.zeros((0, 3)), height).tolist() == [False]


def _skeleton(names, positions) -> Skeleton:
    return Skeleton(tuple(names), np.array([-1] + [0] * (len(names) - 1), np.int32),
                    np.asarray(positions, np.float32), ("body",) * len(names))


def test_mean_joint_error_pairs_same_named_body_joints():
    hips, spine, chest, head = BODY_JOINTS[0], BODY_JOINTS[1], BODY_JOINTS[2], BODY_JOINTS[5]
    ref = _skeleton([hips, spine, chest, "tail"], [[0, 1, 0], [0, 1.2, 0], [0, 1.4, 0], [0, 1, -1]])
    pred = _skeleton([spine, hips, chest, head, "tail"],
                     [[0.2, 1.2, 0], [0, 1.1, 0], [0, 1.4, 0.3], [5, 5, 5], [9, 9, 9]])
    # hips 0.1, spine 0.2, chest 0.3 (head is not in the reference, tail is no body joint): 0.2 / H
    assert real.mean_joint_error(pred, ref, 2.0) == pytest.approx(0.1)
    assert np.isnan(real.mean_joint_error(_skeleton(["tail"], [[0, 0, 0]]), ref, 2.0))


def _marker_cloud() -> Gaussians:
    """Far along +Y (up), less far along +Z (facing), near along +X: the axes can be read back."""
    return _cloud(np.array([[0, 3.0, 0], [0, 0, 2.0], [1.0, 0, 0], [0, 0, 0]]))


def _read_axes(g: Gaussians) -> np.ndarray:
    """A perfect orientation step for _marker_cloud: (3, 3) rotation to +Y up, +Z facing."""
    from drive_core.evaluation.benchmark import _axis_name

    order = np.argsort(-np.linalg.norm(g.means, axis=1))
    return axes_rotation(_axis_name(g.means[order[0]]), _axis_name(g.means[order[1]]))


def test_orientation_turns_count_the_turns_brought_back():
    g = _marker_cloud()
    assert real.orientation_turns(_read_axes, g) == 24
    assert real.orientation_turns(lambda h: np.eye(3), g) == 1  # only the identity turn
    # right only when the turned up axis lies along ±Y: 2 up axes x 4 facings
    along_y = lambda h: _read_axes(h) if abs(h.means[0, 1]) > 1 else np.eye(3)  # noqa: E731
    assert real.orientation_turns(along_y, g) == 8


def test_template_floor_scores_well_on_the_character_it_came_from():
    c = generate_character(5, n_splats=3000, config=T_POSE)
    height, _ = character_height(Rig(c.skeleton, c.skin))
    own = real.template_skeleton(real.template_body((5,), 3000), c.gaussians)
    assert own.names == tuple(BODY_JOINTS)
    figures = real.joint_figures(own, c.skeleton, c.gaussians.means, height, 0.03)
    assert figures["body"]["iou"] == pytest.approx(1.0) and figures["body_mje"] < 1e-5
    assert figures["joints"] == 25 and figures["inside_joints"] == 22 and figures["inside"] >= 0.7
    other = real.template_skeleton(real.template_body((0, 1), 3000), c.gaussians)
    assert real.mean_joint_error(other, c.skeleton, height) < 0.05


def _humanoid_glb(path, seed: int) -> None:
    c = generate_character(seed, n_splats=200, config=T_POSE)
    write_rigged_glb(path, c.skeleton, c.mesh_skin, mesh=(c.mesh_vertices, c.mesh_faces))


@pytest.fixture(scope="module")
def tiny_real(tmp_path_factory):
    """A folder laid out like data/real (index.json + split/category/identity/file) and a flat
    folder of rigged files."""
    root = tmp_path_factory.mktemp("real")
    rows = []

    def add(split, category, identity, file, fmt, status="present"):
        rows.append({"split": split, "category": category, "identity": identity, "format": fmt, "status": status,
                     "file": f"{split}/{category}/{identity}/{file}"})
        path = root / rows[-1]["file"]
        path.parent.mkdir(parents=True)
        return path

    _humanoid_glb(add("val", "stylised", "toon", "toon.glb", "glb"), 2)
    write_glb(add("val", "nonhuman", "ladder", "ladder.glb", "glb"), build())
    add("val", "nonhuman", "beast", "beast.fbx", "fbx").write_bytes(b"FBX")
    add("val", "nonhuman", "lost", "lost.glb", "glb", status="failed")  # in the index, never fetched
    add("val", "realistic", "broken", "broken.glb", "glb").write_bytes(b"not a glb")
    write_glb(add("test", "stylised", "hidden", "hidden.glb", "glb"), build())
    (root / "index.json").write_text(json.dumps({"rows": rows}))
    flat = tmp_path_factory.mktemp("rigged")
    write_glb(flat / "ladder.glb", build())
    return root, flat


@pytest.fixture(scope="module")
def real_report(untrained_models, tiny_real, tmp_path_factory):
    root, flat = tiny_real
    out = tmp_path_factory.mktemp("out") / "real.json"
    stdout = io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(real, "TEMPLATE_SEEDS", (0,))
        with contextlib.redirect_stdout(stdout):
            code = main(["eval", "--models", str(untrained_models), "--real", str(root), "--rigged", str(flat),
                         "--steps", "1", "--threads", "1", "--splats", "800", "--skin-points", "300",
                         "--json", str(out)])
    assert code == 0

    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(out.read_text(), parse_constant=refuse), stdout.getvalue()


def test_real_set_rows_are_grouped_by_category(real_report):
    report, _ = real_report
    rc = report["real_characters"]
    assert rc["template_seeds"] == [0] and report["synthetic"] is None
    rows = rc["real"]["rows"]
    assert rc["real"]["split"] == "val" and [r["file"] for r in rows] == [
        "val/realistic/broken/broken.glb", "val/stylised/toon/toon.glb", "val/nonhuman/beast/beast.fbx",
        "val/nonhuman/ladder/ladder.glb", "val/nonhuman/lost/lost.glb"]  # by category, the test split left out
    status = {r["file"].split("/")[-1]: r["status"] for r in rows}
    assert status == {"broken.glb": "failed", "toon.glb": "scored", "beast.fbx": "failed", "ladder.glb": "scored",
                      "lost.glb": "skipped"}
    assert rc["real"]["counts"] == {"scored": 2, "failed": 2, "skipped": 1}
    assert "beast.fbx: not an FBX file" in rows[2]["error"]  # FBX rows are read (through assimp)
    broken = rows[0]
    assert "broken.glb" in broken["error"] and "\n" not in broken["error"]
    toon = rows[1]
    assert toon["humanoid"] and set(toon["methods"]) == {"gsdiff", "regression", "template", "shape"}
    for key, figures in toon["methods"].items():
        if key == "shape":  # joints along the shape, none named as the body's: all-joint figures only
            assert 0 <= figures["all"]["iou"] <= 1 and figures["joints"] > 5 and figures["body_mje"] is None
        else:
            assert 0 <= figures["body"]["iou"] <= 1 and figures["body_mje"] >= 0 and 0 <= figures["inside"] <= 1
    assert toon["methods"]["template"]["joints"] == 25 and toon["methods"]["template"]["body"]["iou"] > 0.3
    assert 0 <= toon["orientation"]["turns_ok"] <= 24 and toon["orientation"]["turns"] == 24
    assert toon["skin"]["nearest"]["points"] == toon["skin"]["learned"]["points"] == 300
    means = rc["real"]["means"]
    assert list(means["categories"]) == ["realistic", "stylised", "nonhuman"]
    assert means["categories"]["realistic"]["files"] == 0 and means["categories"]["nonhuman"]["files"] == 1
    assert means["humanoid"]["files"] == 1 and means["all"]["files"] == 2
    assert means["humanoid"]["gsdiff"]["body_iou"] == pytest.approx(toon["methods"]["gsdiff"]["body"]["iou"])
    assert means["categories"]["nonhuman"]["template"]["body_iou"] is None  # the ladder names no body joint
    # a flat folder: the importer decides the category
    flat = rc["rigged"]
    assert [(r["file"], r["category"], r["status"]) for r in flat["rows"]] == [("ladder.glb", "nonhuman", "scored")]


def test_real_set_table(real_report):
    _, text = real_report
    assert text.count("bIoU") >= 2 and "template, axes given" in text
    for line in ("mean humanoid (realistic + stylised, 1)", "SKIPPED: not fetched", "FAILED:", "  mean nonhuman (1)"):
        assert line in text
    table = text[text.index("Real characters in"):]
    assert table.index("realistic") < table.index("stylised") < table.index("nonhuman")


def test_unknown_category_and_missing_index_are_one_line_errors(untrained_models, tmp_path, capsys):
    assert main(["eval", "--real", str(tmp_path), "--categories", "robots"]) == 2
    assert main(["eval", "--models", str(untrained_models), "--real", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--categories" in err and "index.json" in err


def test_shared_real_file_uses_the_importer_names(untrained_models):
    path = shared_file("rigged", "khronos_RiggedFigure.glb")
    from drive_core.rigging.rigger import Rigger

    rigger = Rigger.from_pretrained(untrained_models, threads=1)
    entry = real.Entry(path, path.name, None, "glb")
    row = real.evaluate_file({"gsdiff": rigger, "regression": None}, entry, real.template_body((0,), 3000),
                             n_splats=1500, steps=1, skin_points=0)
    assert row["body_names"] and set(row["body_names"]) <= set(BODY_JOINTS)
    assert "J_Bip_C_HeadTop_End" not in row["body_names"]  # the file has no end joints
    body = row["methods"]["gsdiff"]["body"]
    assert body["ref_joints"] == body["pred_joints"] == len(row["body_names"])
    assert row["height"] > 0 and row["skin"]["learned"]["points"] == 1500 and row["methods"]["regression"] is None


def test_drive_eval_has_a_switch_for_every_geometry_step():
    from drive_core.commands.eval import GEOMETRY_FLAGS
    from drive_core.rigging.rigger import GEOMETRY_STEPS

    assert set(GEOMETRY_FLAGS) | {"pull_inside"} == set(GEOMETRY_STEPS)

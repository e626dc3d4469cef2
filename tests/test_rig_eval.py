"""The rigger benchmark (drive_core.evaluation.benchmark, `drive eval --models --data`) on the
tiny dataset with untrained models: the report's structure, the skinning baselines against a
direct numpy computation, missing baselines and strict JSON (real files: tests/test_real_eval.py)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from drive_core.cli import main
from drive_core.data.sample import read_sample
from drive_core.metrics import skin_scores
from drive_core.evaluation import benchmark as ev
from drive_core.rigging.skinning import OVERSHOOT_WEIGHT, SIMILARITY_TEMPERATURE
from drive_core.training.trainset import load_trainset
from drive_core.skeleton import BODY_JOINTS, Skeleton


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def benchmark(untrained_models, tiny_dataset, tmp_path_factory):
    """(report read back from --json, printed lines) of one CLI run on the tiny dataset's test split."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("bench") / "report.json"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["eval", "--models", str(untrained_models), "--data", str(tiny_dataset), "--steps", "1",
                     "--threads", "1", "--json", str(out)])
    assert code == 0
    return _strict_json(out.read_text()), stdout.getvalue().splitlines()


def test_report_has_every_method_and_figure(benchmark, tiny_dataset):
    report, lines = benchmark
    syn = report["synthetic"]
    test_rows = load_trainset(tiny_dataset, progress=False).indices("test")
    assert syn["characters"] == len(test_rows) == len(syn["rows"]) and syn["split"] == "test"
    assert [r["row"] for r in syn["rows"]] == test_rows.tolist()
    methods = syn["methods"]
    assert set(methods) == {"gsdiff", "regression", "gsdiff_noknn"} and syn["notes"] == []
    for key in ev.SKELETON_KEYS:
        for figures in (methods["gsdiff"]["body"], methods["gsdiff"]["all"], methods["regression"]["body"],
                        methods["gsdiff_noknn"]["body"]):
            assert figures[key] is None or 0 <= figures[key] <= (1 if key in ("iou", "precision", "recall") else 10)
    # with its secondary model the regression baseline is scored on every joint, like GSDiff
    assert methods["gsdiff_noknn"]["all"] is None and methods["regression"]["all"]["count"] == len(test_rows)
    assert 0 <= methods["regression"]["all"]["iou"] <= 1
    row = syn["rows"][0]
    # the body subset is the 25 named body joints on both sides; "all" holds the secondary ones too
    assert row["gsdiff"]["body"]["pred_joints"] == row["regression"]["body"]["pred_joints"] == 25
    assert row["gsdiff"]["all"]["ref_joints"] > row["gsdiff"]["body"]["ref_joints"]
    points = len(read_sample(Path(tiny_dataset) / row["file"]).gaussians)
    assert set(syn["skinning"]) == {"learned", "s_init", "nearest"}
    for m in syn["skinning"]:
        assert row["skin"][m]["points"] == points  # every Gaussian, not just the 1024 sampled ones
        assert 0 <= row["skin"][m]["l1"] <= 2
    # an untrained SkinNet's correction is zero: it reproduces S_init
    assert row["skin"]["learned"]["l1"] == pytest.approx(row["skin"]["s_init"]["l1"], abs=1e-3)
    # the table: methods as rows, body then all-joint columns, CD and IoU in %
    text = "\n".join(lines)
    for label in ("GSDiff (body + other + bones)", "Regression baseline", "GSDiff without kNN", "S_init (top-4)",
                  "nearest bone", "body joints", "all joints"):
        assert label in text
    header = next(line for line in lines if line.startswith("method") and "J2J" in line).split()
    assert header == ["method"] + ["J2J", "J2B", "B2B", "IoU", "P", "R"] * 2
    gs = next(line for line in lines if line.startswith("GSDiff (body + other + bones)"))
    cells = gs[len("GSDiff (body + other + bones)"):].split()
    assert float(cells[0]) == pytest.approx(100 * methods["gsdiff"]["body"]["cd_j2j"], abs=0.006)
    assert float(cells[9]) == pytest.approx(100 * methods["gsdiff"]["all"]["iou"], abs=0.006)
    reg = next(line for line in lines if line.startswith("Regression baseline")).split()[2:]
    assert float(reg[9]) == pytest.approx(100 * methods["regression"]["all"]["iou"], abs=0.006)
    noknn = next(line for line in lines if line.startswith("GSDiff without kNN")).split()[3:]
    assert noknn[6:] == ["-"] * 6  # body joints only


def _numpy_skinning_distance(points: np.ndarray, joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(N, J) distance of each point to each joint's bone (segments to its children, or the joint
    itself for a leaf) plus OVERSHOOT_WEIGHT times how far past the segment's end the point lies."""
    p = points.astype(np.float64)
    out = np.full((len(p), len(joints)), np.inf)
    for j in range(len(joints)):
        ends = [c for c in range(len(joints)) if parents[c] == j] or [j]
        a = joints[j].astype(np.float64)
        for c in ends:
            ab = joints[c].astype(np.float64) - a
            length2 = float(ab @ ab)
            u = (p - a) @ ab / length2 if length2 > 0 else np.zeros(len(p))
            t = np.clip(u, 0, 1)
            d = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
            d += OVERSHOOT_WEIGHT * np.maximum(u - 1, 0) * math.sqrt(length2)
            out[:, j] = np.minimum(out[:, j], d)
    return out


def test_s_init_and_nearest_figures_match_a_direct_numpy_computation(benchmark, tiny_dataset):
    report, _ = benchmark
    row = report["synthetic"]["rows"][0]
    sample = read_sample(Path(tiny_dataset) / row["file"])
    sk = sample.skeleton
    d = _numpy_skinning_distance(sample.gaussians.means, sk.positions, sk.parents)
    ref = sample.skin.dense(len(sk))
    n = np.arange(len(d))[:, None]
    # S_init: softmax(-d / tau) over the 8 nearest bones, its 4 heaviest kept and renormalised
    near8 = np.argsort(d, axis=1, kind="stable")[:, :8]
    logits = -d[n, near8] / SIMILARITY_TEMPERATURE
    s = np.exp(logits - logits.max(axis=1, keepdims=True))
    s /= s.sum(axis=1, keepdims=True)
    s_init = np.zeros_like(d)
    s_init[n, near8[:, :4]] = s[:, :4] / s[:, :4].sum(axis=1, keepdims=True)
    nearest = np.zeros_like(d)
    nearest[np.arange(len(d)), d.argmin(axis=1)] = 1.0
    for method, dense in (("s_init", s_init), ("nearest", nearest)):
        want = skin_scores(dense, ref)
        got = row["skin"][method]
        assert got["points"] == want.points
        for key in ("l1", "precision", "recall"):
            assert got[key] == pytest.approx(getattr(want, key), rel=1e-4, abs=1e-6), (method, key)


def test_chunked_skin_figures_equal_skin_scores():
    rng = np.random.default_rng(0)
    n, j = 53, 9
    pi, ri = rng.integers(0, j, (n, 4)), rng.integers(0, j, (n, 4))
    pw, rw = rng.random((n, 4)), rng.random((n, 4))
    pw /= pw.sum(1, keepdims=True)
    rw /= rw.sum(1, keepdims=True)
    got = ev.skin_figures(pi, pw, ri, rw, j, chunk=7)
    want = skin_scores(ev._dense(pi, pw, j), ev._dense(ri, rw, j))
    for key in ("l1", "precision", "recall"):
        assert got[key] == pytest.approx(getattr(want, key), rel=1e-12)


def test_body_subsets_keep_the_body_names_the_reference_has():
    pos = np.arange(25 * 3, dtype=np.float32).reshape(25, 3)
    pred = ev.body_skeleton(pos)
    ref_names = ("J_Bip_C_Hips", "J_Bip_C_Spine", "hair_1", "J_Bip_L_Thumb1")
    ref = Skeleton(ref_names, np.array([-1, 0, 1, 0], np.int32), np.zeros((4, 3), np.float32), ("body",) * 4)
    pb, rb = ev.body_subsets(pred, ref)
    assert pb.names == rb.names == ("J_Bip_C_Hips", "J_Bip_C_Spine")
    np.testing.assert_array_equal(pb.positions, pos[:2])
    assert ev.detected_axes(np.eye(3)) == ("+Y", "+Z")
    assert ev.detected_axes(np.stack([[1, 0, 0], [0, 0, 1], [0, -1, 0]])) == ("+Z", "-Y")
    assert BODY_JOINTS[0] in ev.body_subsets(pred, pred)[0].names


def test_missing_or_wrong_baselines_are_reported_not_fatal(untrained_models, tiny_dataset, tmp_path):
    models = tmp_path / "models"
    (models / "baselines").mkdir(parents=True)
    for name in ("body", "other", "boneflow", "skin", "orientation"):
        shutil.copy(untrained_models / f"{name}.pt", models / f"{name}.pt")
    shutil.copy(untrained_models / "body.pt", models / "baselines" / "body_noknn.pt")  # local_k 8: not the ablation
    report = ev.run_benchmark(models, tiny_dataset, limit=1, steps=1, threads=1, progress=False)
    syn = report["synthetic"]
    assert syn["methods"]["regression"]["skipped"] and syn["methods"]["gsdiff_noknn"]["skipped"]
    assert any("regression.pt: missing" in n for n in syn["notes"])
    assert any("body_noknn.pt" in n and "local_k" in n for n in syn["notes"])
    text = "\n".join(ev.format_report(report))
    assert "GSDiff (body + other + bones)" in text and "Regression baseline  " not in text
    assert "note: " in text and "missing, baseline skipped" in text


def test_regression_without_its_secondary_model_is_scored_on_body_joints(untrained_models, tiny_dataset, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(untrained_models, models)
    (models / "baselines" / "other_regression.pt").unlink()
    syn = ev.run_benchmark(models, tiny_dataset, limit=1, steps=1, threads=1, progress=False)["synthetic"]
    regression = syn["methods"]["regression"]
    assert regression["all"] is None and regression["body"]["count"] == 1 and "secondary_file" not in regression
    assert any("other_regression.pt: missing" in n and "body joints only" in n for n in syn["notes"])


def test_json_ready_makes_strict_json():
    doc = ev.json_ready({"a": float("nan"), "b": np.float32(np.inf), "c": np.arange(2), "d": (np.bool_(True),),
                         "e": np.int64(3)})
    assert json.dumps(doc, allow_nan=False) == '{"a": null, "b": null, "c": [0, 1], "d": [true], "e": 3}'


def test_modes_are_exclusive(untrained_models, tiny_dataset, tmp_path, capsys):
    assert main(["eval"]) == 2
    assert main(["eval", "a.rig.json", "b.rig.json", "--data", str(tiny_dataset)]) == 2
    assert main(["eval", "--models", str(untrained_models)]) == 2
    assert main(["eval", "--models", str(untrained_models), "--data", str(tiny_dataset), "--height", "1"]) == 2
    err = capsys.readouterr().err
    assert "PRED and REF" in err and "--data" in err

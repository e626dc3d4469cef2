"""Dataset build / resume / split / show / export, with a small stand-in character."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from PIL import Image

from drive_core.cli import main
from drive_core.data import dataset
from drive_core.data.demo_character import build_demo_gaussians
from drive_core.data.sample import CharacterSample, read_sample
from drive_core.errors import DriveError
from drive_core.io import load_gaussians
from drive_core.rig import SkinWeights, read_rig
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, Skeleton

pytestmark = pytest.mark.gl


def stand_in(origin: str, splats: int) -> CharacterSample:
    """The demo figure with a crude body skeleton and nearest-joint weights."""
    seed = int(origin.split(":")[1]) % 1000
    g = build_demo_gaussians(n_splats=3000, seed=seed)
    rng = np.random.default_rng(seed)
    joints = np.column_stack([rng.uniform(-0.2, 0.2, 25), np.linspace(0.1, 1.5, 25), np.zeros(25)])
    sk = Skeleton(BODY_JOINTS, np.array(BODY_PARENTS), joints, ("body",) * 25)
    d = np.linalg.norm(g.means[:, None] - joints[None], axis=2)
    skin = SkinWeights.from_dense(g.means, np.exp(-d / 0.05))
    return CharacterSample(g, sk, skin, {"source": origin})


@pytest.fixture
def fake_characters(monkeypatch):
    monkeypatch.setattr(dataset, "make_character", stand_in)


def test_split_is_deterministic_and_exact():
    a = dataset.assign_splits(2400, 7, 1 / 12, 1 / 12)
    assert a == dataset.assign_splits(2400, 7, 1 / 12, 1 / 12)
    assert (a.count("train"), a.count("val"), a.count("test")) == (2000, 200, 200)
    assert a != dataset.assign_splits(2400, 8, 1 / 12, 1 / 12)


def test_build_resume_show_and_export(fake_characters, tmp_path, capsys):
    out = tmp_path / "ds"
    spec = dataset.BuildSpec(out=out, count=4, seed=3, view_size=64, points=256)
    manifest = dataset.build(spec, workers=1, log=lambda m: None)
    files = sorted((out / "samples").iterdir())
    assert len(files) == 4 and len(manifest["samples"]) == 4
    sample = read_sample(files[0])
    assert sample.views.shape == (4, 64, 64, 3) and sample.views.max() > 100
    assert len(sample.fps_index) == 256 and len(set(sample.fps_index.tolist())) == 256
    lo, hi = sample.gaussians.robust_bounds()
    assert abs(lo[1]) < 0.05 and abs(hi[1] - 1) < 0.05  # canonical frame
    np.testing.assert_allclose(sample.skin.joint_weight.sum(axis=1), 1, atol=1e-3)

    # resume: delete one sample, rebuild, only that one is made again
    mtimes = {f.name: f.stat().st_mtime_ns for f in files}
    files[2].unlink()
    logs = []
    dataset.build(spec, workers=1, log=logs.append)
    assert any("3 of 4" in m for m in logs)
    assert files[2].exists() and files[0].stat().st_mtime_ns == mtimes[files[0].name]
    # the same build parameters are required to resume
    with pytest.raises(DriveError, match="other parameters"):
        dataset.build(dataset.BuildSpec(out=out, count=4, seed=4, view_size=64, points=256), workers=1)

    assert main(["dataset", "show", str(out), "--index", "1", "-o", str(tmp_path / "p.png")]) == 0
    preview = np.asarray(Image.open(tmp_path / "p.png"))
    assert preview.shape == (64, 128, 3)
    assert (np.abs(preview.astype(int) - [40, 120, 255]).sum(axis=2) < 30).sum() > 10  # body joints drawn

    assert main(["dataset", "export", str(out), "--index", "1", "--out", str(tmp_path / "char")]) == 0
    g = load_gaussians(tmp_path / "char.ply")
    rig = read_rig(tmp_path / "char.rig.json")
    original = stand_in(manifest["samples"][1]["origin"], 0)
    np.testing.assert_allclose(g.means, original.gaussians.means, atol=1e-4)  # back in file units
    np.testing.assert_allclose(rig.skeleton.positions, original.skeleton.positions, atol=1e-4)
    assert len(rig.skin) == len(g)


def test_tpose_builds_are_recorded_and_not_mixed(fake_characters, tmp_path):
    """`--rest-poses tpose` (the shipped models' data) names its samples' origins apart, records
    itself in the manifest, and a build with the other rest poses is refused in its folder."""
    out = tmp_path / "ds"
    spec = dataset.BuildSpec(out=out, count=3, seed=2, view_size=32, points=64, rest_poses="tpose")
    manifest = dataset.build(spec, workers=1, log=lambda m: None)
    assert manifest["rest_poses"] == "tpose" and dataset.read_manifest(out)["rest_poses"] == "tpose"
    random = dataset.plan(dataset.BuildSpec(out=out, count=3, seed=2))
    for s, r in zip(manifest["samples"], random):
        assert s["origin"] == r["origin"].replace("synthetic:", "synthetic-tpose:")  # same seeds, same split
        assert s["split"] == r["split"]
    with pytest.raises(DriveError, match="other parameters"):
        dataset.build(dataset.BuildSpec(out=out, count=3, seed=2, view_size=32, points=64), workers=1)
    with pytest.raises(DriveError, match="unknown rest poses 'apose'"):
        dataset.BuildSpec(out=out, rest_poses="apose")


def test_tpose_origin_makes_the_unposed_character():
    """A "synthetic-tpose:SEED" sample is the "synthetic:SEED" character with its rest pose
    undone: the same design, the arms horizontal (hands at shoulder height)."""
    if importlib.util.find_spec("anny") is None:
        pytest.skip("MakeHuman body data missing: pip install --no-deps anny==0.6.2")
    flat = dataset.make_character("synthetic-tpose:3", 3000)
    posed = dataset.make_character("synthetic:3", 3000)
    assert flat.description["rest_pose"] == {"arm_drop": 0.0, "elbow_bend": 0.0, "leg_spread": 0.0, "knee_bend": 0.0}
    assert posed.description["rest_pose"]["arm_drop"] > 5  # seed 3 draws a visible drop
    assert flat.skeleton.names == posed.skeleton.names and flat.description["hair"] == posed.description["hair"]
    y = {n: flat.skeleton.positions[i, 1] for i, n in enumerate(flat.skeleton.names)}
    yp = {n: posed.skeleton.positions[i, 1] for i, n in enumerate(posed.skeleton.names)}
    for side in ("L", "R"):
        assert abs(y[f"J_Bip_{side}_Hand"] - y[f"J_Bip_{side}_UpperArm"]) < 0.02
        assert yp[f"J_Bip_{side}_UpperArm"] - yp[f"J_Bip_{side}_Hand"] > 0.05


def test_chibi_builds_are_recorded_and_make_super_deformed_characters(fake_characters, tmp_path):
    """`--proportions chibi` names its samples "synthetic-chibi:SEED" (the seeds and split of the
    plain build), records itself in the manifest and cannot be asked for in the T-pose."""
    out = tmp_path / "ds"
    manifest = dataset.build(dataset.BuildSpec(out=out, count=3, seed=2, view_size=32, points=64,
                                               proportions="chibi"), workers=1, log=lambda m: None)
    assert dataset.read_manifest(out)["proportions"] == "chibi"
    plain = dataset.plan(dataset.BuildSpec(out=out, count=3, seed=2))
    assert "proportions" not in dataset.BuildSpec(out=out).parameters()  # older manifests stay valid
    for s, r in zip(manifest["samples"], plain):
        assert s["origin"] == r["origin"].replace("synthetic:", "synthetic-chibi:") and s["split"] == r["split"]
    with pytest.raises(DriveError, match="random rest poses only"):
        dataset.BuildSpec(out=out, proportions="chibi", rest_poses="tpose")
    with pytest.raises(DriveError, match="unknown proportions 'tall'"):
        dataset.BuildSpec(out=out, proportions="tall")


def test_chibi_origin_makes_the_character_with_a_bigger_head():
    if importlib.util.find_spec("anny") is None:
        pytest.skip("MakeHuman body data missing: pip install --no-deps anny==0.6.2")
    chibi = dataset.make_character("synthetic-chibi:3", 3000)
    plain = dataset.make_character("synthetic:3", 3000)
    assert chibi.description["chibi"]["head"] > 1.3 and plain.description["chibi"]["head"] == 1.0
    assert chibi.description["hair"] == plain.description["hair"]  # the same design, deformed


def test_show_reports_unbuilt_and_out_of_range_samples(fake_characters, tmp_path, capsys):
    out = tmp_path / "ds"
    dataset.build(dataset.BuildSpec(out=out, count=2, view_size=32, points=64), workers=1, log=lambda m: None)
    assert main(["dataset", "show", str(out), "--index", "5", "-o", str(tmp_path / "x.png")]) == 2
    assert "out of range" in capsys.readouterr().err
    (out / "samples" / "000001.npz").unlink()
    assert main(["dataset", "export", str(out), "--index", "1", "--out", str(tmp_path / "c")]) == 2
    assert "not been built" in capsys.readouterr().err
    json.loads((out / "manifest.json").read_text())


def test_build_from_real_rigged_files(tmp_path):
    from tests.conftest import shared_file

    folder = shared_file("rigged")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("khronos_CesiumMan.glb", "godotvrm_Godette_vrm_v4.vrm"):
        (src / name).symlink_to(folder / name)
    out = tmp_path / "ds"
    dataset.build(dataset.BuildSpec(out=out, source=str(src), splats=4000, view_size=64, points=256),
                  workers=1, log=lambda m: None)
    manifest = dataset.read_manifest(out)
    origins = [s["origin"] for s in manifest["samples"]]
    assert origins[0].endswith("godotvrm_Godette_vrm_v4.vrm") and origins[1].endswith("khronos_CesiumMan.glb")
    godette = read_sample(out / manifest["samples"][0]["file"])
    assert len(godette.skeleton) == 68 and godette.skeleton.groups.count("hair") == 14
    assert godette.views[0].max() > 50  # the front view shows the character
    np.testing.assert_allclose(godette.skin.joint_weight.sum(axis=1), 1, atol=1e-3)


def test_a_fetched_real_folder_keeps_its_manifest_split_and_category(tmp_path):
    """`--from` a `dataset fetch-real` folder: the rows' own splits and categories, FBX rows kept,
    rows of other formats and failed rows left out, `categories` picking some; an unknown category is refused by name."""
    from skinned_gltf_builder import build, write_glb

    real = tmp_path / "real"
    rows = []
    for i, (split, category) in enumerate([("val", "realistic"), ("train", "nonhuman"), ("test", "stylised")]):
        path = real / split / category / f"c{i}" / f"c{i}.glb"
        path.parent.mkdir(parents=True)
        write_glb(path, build())
        rows.append({"split": split, "category": category, "file": str(path.relative_to(real)), "status": "present"})
    rows.append({"split": "train", "category": "realistic", "file": "train/realistic/x/x.fbx", "status": "present"})
    rows.append({"split": "train", "category": "realistic", "file": "train/realistic/z/z.blend", "status": "present"})
    rows.append({"split": "train", "category": "realistic", "file": "train/realistic/y/y.glb", "status": "failed"})
    (real / "index.json").write_text(json.dumps({"rows": rows}))
    samples = dataset.plan(dataset.BuildSpec(out=tmp_path / "ds", source=str(real)))
    assert [(s["split"], s["category"]) for s in samples] == [("val", "realistic"), ("train", "nonhuman"),
                                                               ("test", "stylised"), ("train", "realistic")]
    assert all(s["origin"].endswith(f"c{i}.glb") for i, s in enumerate(samples[:3]))
    assert samples[3]["origin"].endswith("x.fbx")
    picked = dataset.plan(dataset.BuildSpec(out=tmp_path / "ds", source=str(real), categories=("stylised",)))
    assert [s["category"] for s in picked] == ["stylised"]
    with pytest.raises(DriveError, match="no category animal"):
        dataset.plan(dataset.BuildSpec(out=tmp_path / "ds", source=str(real), categories=("animal",)))


def test_humanoid_rigs_keeps_the_files_whose_rigs_import_as_humanoid(tmp_path):
    """`--humanoid-rigs` over a fetched folder: Godette (every core body joint named) stays and
    CesiumMan (no shoulders) goes, whatever the manifest's category; the build's parameters say so."""
    from tests.conftest import shared_file

    folder = shared_file("rigged")
    real = tmp_path / "real"
    rows = []
    for split, name in (("train", "khronos_CesiumMan.glb"), ("val", "godotvrm_Godette_vrm_v4.vrm")):
        path = real / split / "nonhuman" / name.split(".")[0] / name
        path.parent.mkdir(parents=True)
        path.symlink_to(folder / name)
        rows.append({"split": split, "category": "nonhuman", "file": str(path.relative_to(real)), "status": "present"})
    (real / "index.json").write_text(json.dumps({"rows": rows}))
    spec = dataset.BuildSpec(out=tmp_path / "ds", source=str(real), categories=("nonhuman",), humanoid_rigs=True)
    samples = dataset.plan(spec)
    assert [(s["split"], s["category"]) for s in samples] == [("val", "nonhuman")]
    assert samples[0]["origin"].endswith("godotvrm_Godette_vrm_v4.vrm")
    assert spec.parameters()["humanoid_rigs"] is True
    assert len(dataset.plan(dataset.BuildSpec(out=tmp_path / "ds", source=str(real)))) == 2

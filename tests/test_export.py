"""`drive export glb|bvh|ply-sequence`: rigged GLB (splats and meshes), retargeted BVH, posed PLYs."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from rigged_fixtures import WALK, write_rigged_character

from drive_core.workflows.character import clip_for_rig
from drive_core.cli import main
from drive_core.io.gltf_export import EXTENSION
from drive_core.rig import read_rig

_COMPONENTS = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    return write_rigged_character(tmp_path_factory.mktemp("rigged"))


@pytest.fixture(scope="module")
def splat_glb(rigged, tmp_path_factory):
    out = tmp_path_factory.mktemp("glb") / "char.glb"
    assert main(["export", "glb", str(rigged.splats), "--rig", str(rigged.splat_rig), "--motion", str(WALK),
                 "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def mesh_glb(rigged, tmp_path_factory):
    out = tmp_path_factory.mktemp("glb") / "body.glb"
    assert main(["export", "glb", str(rigged.mesh), "--rig", str(rigged.mesh_rig), "-o", str(out)]) == 0
    return out


def _load(path):
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()

    def accessor(index: int) -> np.ndarray:
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        width = _WIDTH[acc.type]
        start = (view.byteOffset or 0) + (acc.byteOffset or 0)
        data = np.frombuffer(blob, dtype=_COMPONENTS[acc.componentType], count=acc.count * width, offset=start)
        return data.reshape(acc.count, width) if width > 1 else data

    return gltf, accessor


def _dense(joints: np.ndarray, weights: np.ndarray, count: int) -> np.ndarray:
    out = np.zeros((len(joints), count))
    np.add.at(out, (np.repeat(np.arange(len(joints)), 4), joints.astype(np.int64).ravel()), weights.ravel())
    return out


def _rest_world(gltf) -> np.ndarray:
    """(J, 4, 4) joint world matrices from the nodes' translations, walking the glTF hierarchy."""
    joints = gltf.skins[0].joints
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    world = {}

    def of(node: int) -> np.ndarray:
        if node not in world:
            local = np.eye(4)
            local[:3, 3] = gltf.nodes[node].translation or (0.0, 0.0, 0.0)
            assert gltf.nodes[node].rotation is None and gltf.nodes[node].scale is None
            world[node] = (of(parent[node]) if node in parent else np.eye(4)) @ local
        return world[node]

    return np.stack([of(j) for j in joints])


def test_splat_glb_skin_attributes_and_animation(rigged, splat_glb):
    gltf, accessor = _load(splat_glb)
    rig = read_rig(rigged.splat_rig)
    skeleton = rig.skeleton
    skin = gltf.skins[0]
    assert len(skin.joints) == len(skeleton)
    assert [gltf.nodes[j].name for j in skin.joints] == list(skeleton.names)
    world = _rest_world(gltf)
    np.testing.assert_allclose(world[:, :3, 3], skeleton.positions, atol=1e-5)
    inverse_bind = accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    np.testing.assert_allclose(inverse_bind @ world, np.broadcast_to(np.eye(4), world.shape), atol=1e-5)

    raw = json.loads(gltf.to_json())["meshes"][0]["primitives"][0]
    attrs = raw["attributes"]
    assert raw["mode"] == 0 and EXTENSION in raw["extensions"] and EXTENSION in gltf.extensionsUsed
    for name in ("SCALE", "ROTATION", "OPACITY", "SH_DEGREE_0_COEF_0"):
        assert f"{EXTENSION}:{name}" in attrs
    g = rigged.character.gaussians
    np.testing.assert_allclose(accessor(attrs["POSITION"]), g.means, atol=1e-6)
    np.testing.assert_allclose(accessor(attrs[f"{EXTENSION}:OPACITY"]), g.opacities, atol=1e-6)
    rotation = accessor(attrs[f"{EXTENSION}:ROTATION"])
    np.testing.assert_allclose(np.linalg.norm(rotation, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(accessor(attrs["COLOR_0"])[:, 3], g.opacities, atol=1e-6)
    dense = _dense(accessor(attrs["JOINTS_0"]), accessor(attrs["WEIGHTS_0"]), len(skeleton))
    np.testing.assert_allclose(dense, rig.skin.dense(len(skeleton)), atol=1e-6)

    motion = clip_for_rig(skeleton, WALK, points=rig.skin.points)
    animation = gltf.animations[0]
    assert len(animation.channels) == len(skeleton) + 1
    times = gltf.accessors[animation.samplers[0].input]
    assert times.count == motion.frame_count == 34
    assert times.min == [0.0] and times.max == pytest.approx([(motion.frame_count - 1) / motion.fps])
    by_target = {(c.target.node, c.target.path): animation.samplers[c.sampler].output for c in animation.channels}
    np.testing.assert_allclose(accessor(by_target[0, "translation"]), motion.root_translation, atol=1e-6)
    hips_rot = accessor(by_target[0, "rotation"])
    same = np.abs(np.sum(hips_rot * motion.rotations[:, 0][:, [1, 2, 3, 0]], axis=1))
    np.testing.assert_allclose(same, 1.0, atol=1e-5)


def test_mesh_glb_is_skinned_triangles(rigged, mesh_glb):
    gltf, accessor = _load(mesh_glb)
    rig = read_rig(rigged.mesh_rig)
    raw = json.loads(gltf.to_json())["meshes"][0]["primitives"][0]
    attrs = raw["attributes"]
    assert raw["mode"] == 4 and "extensionsUsed" not in json.loads(gltf.to_json())
    np.testing.assert_allclose(accessor(attrs["POSITION"]), rig.skin.points, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(accessor(attrs["NORMAL"]), axis=1), 1.0, atol=1e-5)
    assert accessor(raw["indices"]).max() < len(rig.skin)
    dense = _dense(accessor(attrs["JOINTS_0"]), accessor(attrs["WEIGHTS_0"]), len(rig.skeleton))
    np.testing.assert_allclose(dense, rig.skin.dense(len(rig.skeleton)), atol=1e-6)
    assert not gltf.animations


def test_mesh_rig_of_another_vertex_count_is_one_line(rigged, tmp_path, capsys):
    assert main(["export", "glb", str(rigged.mesh), "--rig", str(rigged.splat_rig), "-o", str(tmp_path / "x.glb")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mesh vertices" in err and not (tmp_path / "x.glb").exists()


@pytest.fixture(scope="session")
def gltf_validator(tmp_path_factory):
    """The npm gltf-validator package folder: installed once per session into a temporary folder."""
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node/npm are not installed, so the Khronos glTF validator cannot run")
    prefix = tmp_path_factory.mktemp("gltf_validator")
    try:
        subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--prefix", str(prefix), "gltf-validator"],
                       check=True, capture_output=True, timeout=120)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"npm could not install gltf-validator: {exc}")
    script = prefix / "validate.js"
    script.write_text(
        'const fs = require("fs");\n'
        f'const validator = require({json.dumps(str(prefix / "node_modules" / "gltf-validator"))});\n'
        "validator.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])), {maxIssues: 0})\n"
        "  .then((report) => console.log(JSON.stringify(report)))\n"
        "  .catch((error) => { console.error(String(error)); process.exit(1); });\n")
    return script


def _validate(script, path) -> list[dict]:
    done = subprocess.run(["node", str(script), str(path)], check=True, capture_output=True, text=True, timeout=60)
    return json.loads(done.stdout)["issues"]["messages"]


def test_khronos_validator_accepts_the_glbs(gltf_validator, splat_glb, mesh_glb):
    splat_issues = _validate(gltf_validator, splat_glb)
    errors = [m for m in splat_issues if m["severity"] == 0]
    attrs = json.loads(_load(splat_glb)[0].to_json())["meshes"][0]["primitives"][0]["attributes"]
    extension_attrs = {f"/meshes/0/primitives/0/attributes/{a}" for a in attrs if a.startswith(EXTENSION + ":")}
    # the validator does not know the extension yet: one error per extension attribute, nothing else
    assert {m["code"] for m in errors} == {"MESH_PRIMITIVE_INVALID_ATTRIBUTE"}, errors
    assert sorted(m["pointer"] for m in errors) == sorted(extension_attrs)
    assert all(m["code"] == "UNSUPPORTED_EXTENSION" for m in splat_issues if m["severity"] != 0), splat_issues
    assert _validate(gltf_validator, mesh_glb) == []


def test_bvh_export_reads_back_with_the_rig_joints(rigged, tmp_path):
    from drive_core.io.bvh import read_bvh

    out = tmp_path / "walk_rig.bvh"
    assert main(["export", "bvh", "--rig", str(rigged.splat_rig), "--motion", str(WALK), "-o", str(out)]) == 0
    back = read_bvh(out)
    rig = read_rig(rigged.splat_rig)
    skeleton = rig.skeleton
    assert sorted(back.joint_names) == sorted(skeleton.names)
    assert back.frame_count == read_bvh(WALK).frame_count
    motion = clip_for_rig(skeleton, WALK, points=rig.skin.points)
    order = [skeleton.names.index(n) for n in back.joint_names]
    np.testing.assert_allclose(back.global_positions(), motion.global_positions()[:, order], atol=1e-4)


def test_ply_sequence_frames_are_the_lbs_posed_means(rigged, tmp_path):
    from drive_core.animation.lbs import skin_points
    from drive_core.pose import skinning_matrices
    from drive_core.io import load_gaussians

    out = tmp_path / "seq"
    assert main(["export", "ply-sequence", str(rigged.splats), "--rig", str(rigged.splat_rig), "--motion", str(WALK),
                 "--out", str(out), "--fps", "5"]) == 0
    rig = read_rig(rigged.splat_rig)
    motion = clip_for_rig(rig.skeleton, WALK, fps=5, points=rig.skin.points)
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame_{i:04d}.ply" for i in range(motion.frame_count)]
    bones = skinning_matrices(motion, rig.skeleton)
    rest = load_gaussians(rigged.splats).means
    for f in (0, motion.frame_count // 2, motion.frame_count - 1):
        expected = skin_points(rest, bones[f], rig.skin.joint_index, rig.skin.joint_weight)
        np.testing.assert_allclose(load_gaussians(out / names[f]).means, expected, atol=1e-5)
    assert not np.allclose(load_gaussians(out / names[-1]).means, rest, atol=1e-3)

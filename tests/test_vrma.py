"""VRM Animation (.vrma) reading: a hand-made file against a numpy twin of glTF node animation,
the shared files against three-vrm-animation, read_motion's dispatch, retargeting onto a rig, and
hostile files (hypothesis)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REPO_ROOT, shared_file
from drive_core.errors import DriveError, DriveFormatError
from drive_core.io.gltf_export import FLOAT, Binary, glb_bytes
from drive_core.io.motion_file import read_motion
from drive_core.io.vrma import read_vrma
from drive_core.motion import Motion
from drive_core.rotation import quat_to_matrix

NODE_MODULES = Path(os.environ.get("DRIVE_VRM_CLIENT_MODULES", "/tmp/drive_vrm_client/node_modules"))
CLIENT = REPO_ROOT / "tests" / "vrm_client"

# Nodes: 0 "root" (a plain node turned 90 degrees about Y), 1 hips, 2 spine, 3 a plain node, 4 head,
# 5 leftUpperLeg. Rest rotations x, y, z, w; keys at 0, 0.5, 1 s (2 fps).
S = np.sqrt(0.5)
REST = [
    {"name": "root", "rotation": [0.0, S, 0.0, S], "children": [1]},
    {"name": "hips", "translation": [0.0, 0.9, 0.0], "rotation": [S, 0.0, 0.0, S], "children": [2, 5]},
    {"name": "spine", "translation": [0.0, 0.0, 0.2], "rotation": [0.0, 0.0, S, S], "children": [3]},
    {"name": "twist", "translation": [0.1, 0.0, 0.0], "children": [4]},
    {"name": "head", "translation": [0.2, 0.0, 0.0], "rotation": [0.0, 0.0, -S, S]},
    {"name": "leftUpperLeg", "translation": [0.1, 0.0, -0.05]},
]
BONES = {"hips": 1, "spine": 2, "head": 4, "leftUpperLeg": 5}
TIMES = np.array([0.0, 0.5, 1.0])
HIPS_T = np.array([[0.0, 0.9, 0.0], [0.1, 0.95, 0.0], [0.3, 0.9, 0.1]])
SPINE_Q = np.array([[0.0, 0.0, S, S], [0.3, 0.0, S, S], [0.0, 0.5, 0.5, 0.7]])  # keys (normalised below)
TWIST_Q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, np.sin(0.3), np.cos(0.3)]])


def vrma_bytes(extension: dict | None = None, interpolation: str = "LINEAR") -> bytes:
    out = Binary()
    times = out.add(TIMES, FLOAT, bounds=True)
    values = {"translation": HIPS_T, "spine": SPINE_Q / np.linalg.norm(SPINE_Q, axis=1, keepdims=True),
              "twist": TWIST_Q}
    samplers, channels = [], []
    for node, path, key in ((1, "translation", "translation"), (2, "rotation", "spine"), (3, "rotation", "twist")):
        data = values[key]
        if interpolation == "CUBICSPLINE":  # zero tangents around each value
            data = np.stack([np.zeros_like(data), data, np.zeros_like(data)], axis=1).reshape(-1, data.shape[1])
        samplers.append({"input": times, "output": out.add(data, FLOAT), "interpolation": interpolation})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})
    ext = extension if extension is not None else {
        "specVersion": "1.0", "humanoid": {"humanBones": {b: {"node": n} for b, n in BONES.items()}}}
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": REST,
           "animations": [{"samplers": samplers, "channels": channels}],
           "extensionsUsed": ["VRMC_vrm_animation"], "extensions": {"VRMC_vrm_animation": ext}}
    return glb_bytes(doc, out)


def _trs(node: dict, t=None, q=None) -> np.ndarray:
    m = np.eye(4)
    x, y, z, w = q if q is not None else node.get("rotation", [0.0, 0.0, 0.0, 1.0])
    m[:3, :3] = quat_to_matrix(np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z]))
    m[:3, 3] = t if t is not None else node.get("translation", [0.0, 0.0, 0.0])
    return m


def twin_world(frame: int) -> dict[int, np.ndarray]:
    """World matrices of the nodes at key `frame`, composed directly from the node TRS."""
    spine = SPINE_Q[frame] / np.linalg.norm(SPINE_Q[frame])
    local = {0: _trs(REST[0]), 1: _trs(REST[1], t=HIPS_T[frame]), 2: _trs(REST[2], q=spine),
             3: _trs(REST[3], q=TWIST_Q[frame]), 4: _trs(REST[4]), 5: _trs(REST[5])}
    parent = {1: 0, 2: 1, 3: 2, 4: 3, 5: 1}
    world = {0: local[0]}
    for i in (1, 2, 3, 4, 5):
        world[i] = world[parent[i]] @ local[i]
    return world


@pytest.fixture
def vrma_file(tmp_path) -> Path:
    path = tmp_path / "clip.vrma"
    path.write_bytes(vrma_bytes())
    return path


def test_hand_made_vrma_matches_the_node_animation_twin(vrma_file):
    m = read_vrma(vrma_file)
    assert m.joint_names == ("hips", "spine", "leftUpperLeg", "head")
    assert list(m.parents) == [-1, 0, 0, 1]  # head hangs from spine across the plain "twist" node
    assert m.fps == 2.0 and m.frame_count == 3 and m.duration == 1.5
    rest = twin_world_rest()
    np.testing.assert_allclose(m.offsets[0], rest[1][:3, 3], atol=1e-6)
    np.testing.assert_allclose(m.offsets[3], rest[4][:3, 3] - rest[2][:3, 3], atol=1e-6)
    nodes = [BONES[b] for b in m.joint_names]
    fk = m.global_transforms().astype(np.float64)
    for f in range(3):
        world = twin_world(f)
        expected_pos = np.array([world[n][:3, 3] for n in nodes])
        np.testing.assert_allclose(fk[f, :, :3, 3], expected_pos, atol=1e-5)
        # the Motion's world rotation is the change from the rest world rotation: G · Wᵀ
        for j, n in enumerate(nodes):
            np.testing.assert_allclose(fk[f, j, :3, :3], world[n][:3, :3] @ rest[n][:3, :3].T, atol=1e-5)
    np.testing.assert_allclose(m.root_translation, [twin_world(f)[1][:3, 3] for f in range(3)], atol=1e-6)


def twin_world_rest() -> dict[int, np.ndarray]:
    local = {i: _trs(n) for i, n in enumerate(REST)}
    parent = {1: 0, 2: 1, 3: 2, 4: 3, 5: 1}
    world = {0: local[0]}
    for i in (1, 2, 3, 4, 5):
        world[i] = world[parent[i]] @ local[i]
    return world


def test_step_and_cubic_spline_channels_give_the_key_values(tmp_path):
    """Frames fall on the keys (the key rate), where STEP and CUBICSPLINE give the key values as
    LINEAR does."""
    linear = read_vrma(_write(tmp_path / "a.vrma", vrma_bytes()))
    for kind in ("STEP", "CUBICSPLINE"):
        other = read_vrma(_write(tmp_path / f"{kind}.vrma", vrma_bytes(interpolation=kind)))
        np.testing.assert_allclose(np.abs(np.sum(other.rotations * linear.rotations, axis=-1)), 1.0, atol=1e-5)
        np.testing.assert_allclose(other.root_translation, linear.root_translation, atol=1e-6)


def test_resampling_a_vrma_clip_slerps_between_keys(vrma_file):
    m = read_vrma(vrma_file).resampled(4.0)
    assert m.frame_count == 5
    halfway = 0.5 * (twin_world(0)[1][:3, 3] + twin_world(1)[1][:3, 3])
    np.testing.assert_allclose(m.root_translation[1], halfway, atol=1e-6)


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("extension, problem", [
    ({}, "humanBones must be an object"),
    ({"humanoid": {"humanBones": {"spine": {"node": 2}}}}, "no hips bone"),
    ({"humanoid": {"humanBones": {"hips": {"node": 99}}}}, "index 99"),
    ({"humanoid": {"humanBones": {"hips": {"node": 1}, "spine": {"node": 1}}}}, "another bone uses"),
    ({"humanoid": {"humanBones": {"hips": {"node": 2}, "spine": {"node": 1}}}}, "does not lie below the hips"),
])
def test_bad_humanoid_maps_are_one_line_errors_naming_the_file(tmp_path, extension, problem):
    path = _write(tmp_path / "bad.vrma", vrma_bytes(extension))
    with pytest.raises(DriveFormatError) as info:
        read_vrma(path)
    assert problem in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)


def test_read_motion_dispatches_by_extension(tmp_path, vrma_file):
    assert read_motion(vrma_file).joint_names[0] == "hips"
    from drive_core.resources import asset_path

    assert isinstance(read_motion(asset_path("motions", "walk.bvh")), Motion)
    other = _write(tmp_path / "clip.fbx", b"x")
    with pytest.raises(DriveFormatError, match=r"clip\.fbx: not a motion file \(\.fbx\): use \.bvh or \.vrma"):
        read_motion(other)


def test_a_non_vrma_glb_is_refused(tmp_path):
    out = Binary()
    path = _write(tmp_path / "plain.vrma", glb_bytes({"asset": {"version": "2.0"}, "nodes": [{}]}, out))
    with pytest.raises(DriveFormatError, match="no VRMC_vrm_animation extension"):
        read_vrma(path)


# ----------------------------------------------------------------------------- shared files
@pytest.mark.parametrize("name, frames, fps, bones", [
    ("threevrm_test.vrma", 7, 2.0, 51),
    ("vrmaddon_hips_spine_twisting.vrma", 1800, 30.0, 17),
])
def test_shared_vrma_files_read(name, frames, fps, bones):
    m = read_vrma(shared_file("vrma", name))
    assert (m.frame_count, m.fps, len(m.joint_names)) == (frames, fps, bones)
    assert np.all(np.isfinite(m.global_positions()))


def _node_ok() -> bool:
    return shutil.which("node") is not None and (NODE_MODULES / "@pixiv" / "three-vrm-animation").is_dir()


@pytest.mark.parametrize("name", ["threevrm_test.vrma", "vrmaddon_hips_spine_twisting.vrma"])
def test_shared_vrma_rotations_agree_with_three_vrm_animation(name):
    path = shared_file("vrma", name)
    if not _node_ok():
        pytest.skip(f"node or three-vrm-animation under {NODE_MODULES} is missing")
    run = subprocess.run(["node", str(CLIENT / "vrma_tracks.mjs"), str(NODE_MODULES), str(path)],
                         capture_output=True, text=True, timeout=60, check=True)
    tracks = json.loads(run.stdout)
    m = read_vrma(path)
    worst = 0.0
    for bone, track in tracks["rotation"].items():
        frames = np.round(np.array(track["times"]) * m.fps).astype(int)
        theirs = np.array(track["values"]).reshape(-1, 4)[:, [3, 0, 1, 2]]
        ours = m.rotations[frames, m.joint_names.index(bone)].astype(np.float64)
        dot = np.clip(np.abs(np.sum(ours * theirs, axis=1)), 0.0, 1.0)
        worst = max(worst, float(np.degrees(2 * np.arccos(dot)).max()))
    assert worst < 1.0
    for bone, track in tracks["translation"].items():
        frames = np.round(np.array(track["times"]) * m.fps).astype(int)
        np.testing.assert_allclose(m.root_translation[frames], np.array(track["values"]).reshape(-1, 3), atol=1e-5)


def test_a_shared_vrma_retargets_onto_a_synthetic_rig():
    from drive_core.animation.retarget import retarget
    from drive_core.data.synthetic import generate_character

    source = read_vrma(shared_file("vrma", "threevrm_test.vrma"))
    result = retarget(source, generate_character(0, n_splats=200).skeleton)
    assert result.convention == "vrm" and result.missing == ("J_Bip_C_UpperChest",)  # the file has none
    assert result.motion.frame_count == 7 and np.all(np.isfinite(result.motion.rotations))


# ----------------------------------------------------------------------------- hostile files
FUZZ = settings(max_examples=200, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SEED = vrma_bytes()


def _check(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        result = read_vrma(path)
    except DriveFormatError as exc:
        assert path.name in str(exc) and "\n" not in str(exc)
        return
    except DriveError:
        return
    assert isinstance(result, Motion)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(SEED) - 1), st.integers(0, 255)), min_size=1, max_size=8))
def test_mutated_vrma_bytes_raise_only_format_errors(tmp_path, edits):
    data = bytearray(SEED)
    for at, value in edits:
        data[at] = value
    _check(tmp_path / "fuzz.vrma", bytes(data))


_JSON = st.recursive(st.none() | st.booleans() | st.integers(-3, 99) | st.floats(allow_nan=True) | st.text(max_size=4),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
                     max_leaves=12)


@FUZZ
@given(st.sampled_from(["humanoid", "humanBones", "hips", "node"]), _JSON)
def test_hostile_humanoid_values_raise_only_format_errors(tmp_path, where, value):
    ext = {"specVersion": "1.0", "humanoid": {"humanBones": {b: {"node": n} for b, n in BONES.items()}}}
    if where == "humanoid":
        ext["humanoid"] = value
    elif where == "humanBones":
        ext["humanoid"]["humanBones"] = value
    elif where == "hips":
        ext["humanoid"]["humanBones"]["hips"] = value
    else:
        ext["humanoid"]["humanBones"]["spine"] = {"node": value}
    _check(tmp_path / "hostile.vrma", vrma_bytes(ext))

"""The skinned glTF/GLB/VRM importer, training samples from rigged files and `drive import`:
hand-built files with known answers, the real files in ../shared/data/rigged (skipped when
absent), compressed files, and property tests on malformed input."""

from __future__ import annotations

import copy
import dataclasses
import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.cli import main
from drive_core.data.rigged_sample import rigged_sample
from drive_core.errors import DriveError, DriveFormatError
from drive_core.io.gltf import OPTIONAL_BODY_JOINTS, RiggedMesh, load_rigged
from drive_core.io.humanoid import fuzzy_body_names
from drive_core.rig import read_rig
from drive_core.skeleton import CORE_BODY_JOINTS, Skeleton
from skinned_gltf_builder import DENSE_WEIGHTS, FACES, JOINT_WORLD, build, write_glb, write_gltf

RIGGED = Path(__file__).resolve().parents[2] / "shared" / "data" / "rigged"
UPPER_CHEST = {"J_Bip_C_UpperChest"}
SHOULDERS = {"J_Bip_L_Shoulder", "J_Bip_R_Shoulder"}
# file -> (joints in its skins, core body joints it lacks, where body names come from, facing rule word)
REAL_FILES = {
    "khronos_CesiumMan.glb": (19, UPPER_CHEST | SHOULDERS, "fuzzy", "toes"),
    "khronos_RiggedFigure.glb": (19, UPPER_CHEST | SHOULDERS, "fuzzy", "toes"),
    "khronos_RiggedSimple.glb": (2, set(CORE_BODY_JOINTS), "fuzzy", "kept"),
    "khronos_Fox.glb": (24, UPPER_CHEST | SHOULDERS | {"J_Bip_L_ToeBase", "J_Bip_R_ToeBase"}, "fuzzy", "left side"),
    "kenney_mini_character-female-a.glb": (7, set(CORE_BODY_JOINTS) - {  # its root is at the floor: no hips
        "J_Bip_C_Spine", "J_Bip_C_Head", "J_Bip_L_UpperArm", "J_Bip_R_UpperArm", "J_Bip_L_UpperLeg",
        "J_Bip_R_UpperLeg"}, "fuzzy", "left side"),
    "madjin_cryptovoxels.vrm": (57, UPPER_CHEST, "vrm0", "vrm0"),
    "godotvrm_Godette_vrm_v4.vrm": (68, UPPER_CHEST, "vrm0", "vrm0"),
    "valid_Asian_F_1_Casual_plain.glb": (114, set(), "mixamo", "toes"),
    "valid_Black_M_1_Busi_plain.glb": (84, set(), "mixamo", "toes"),
    "assimp_BCN_Epileptic_conv.glb": (54, set(), "fuzzy", "toes"),
}


def real_file(name: str) -> Path:
    path = RIGGED / name
    if not path.exists():
        pytest.skip(f"{path} is not available (../shared/data is absent)")
    return path


@pytest.fixture(scope="module")
def loaded():
    """name -> RiggedMesh, each real file read once."""
    cache: dict[str, RiggedMesh] = {}

    def get(name: str) -> RiggedMesh:
        if name not in cache:
            cache[name] = load_rigged(real_file(name))
        return cache[name]
    return get


# ----------------------------------------------------------------------------- hand-built files
@pytest.mark.parametrize("variant", [{}, {"weights": "ubyte"}, {"two_sets": True}, {"rotated_bind": True},
                                     {"ibm": False}])
def test_hand_built_glb_gives_back_its_joints_and_weights(tmp_path, variant):
    built = build(**variant)
    rigged = load_rigged(write_glb(tmp_path / "ladder.glb", built))
    sk = rigged.skeleton
    assert sk.names == ("root", "mid", "tip") and list(sk.parents) == [-1, 0, 1]
    np.testing.assert_allclose(sk.positions, JOINT_WORLD, atol=1e-6)
    np.testing.assert_allclose(rigged.vertices, built.vertices, atol=1e-6)  # the mesh node's offset is ignored
    np.testing.assert_array_equal(rigged.faces, FACES)
    tolerance = 1.0 / 255 if variant.get("weights") == "ubyte" else 1e-6
    np.testing.assert_allclose(rigged.skin.dense(3), DENSE_WEIGHTS, atol=tolerance)
    np.testing.assert_allclose(rigged.skin.joint_weight.sum(axis=1), 1.0, atol=1e-6)
    assert set(sk.groups) == {"body"} and not rigged.humanoid and rigged.body_found == ()
    np.testing.assert_array_equal(rigged.facing_matrix, np.eye(4))


def test_skins_are_merged_by_node_and_disagreeing_binds_are_reported(tmp_path):
    rigged = load_rigged(write_glb(tmp_path / "two.glb", build(second_skin_shift=0.0)))
    assert rigged.skeleton.names == ("root", "mid", "tip")
    with pytest.warns(UserWarning, match="skin 1 binds joint node 4 0.3 away from skin 0; using skin 0"):
        rigged = load_rigged(write_glb(tmp_path / "two.glb", build(second_skin_shift=0.3)))
    np.testing.assert_allclose(rigged.skeleton.positions, JOINT_WORLD, atol=1e-6)


@pytest.mark.parametrize("embedded", [True, False])
def test_gltf_with_embedded_or_external_buffer_reads_like_the_glb(tmp_path, embedded):
    built = build()
    rigged = load_rigged(write_gltf(tmp_path / "ladder.gltf", built, embedded))
    np.testing.assert_allclose(rigged.vertices, built.vertices, atol=1e-6)
    np.testing.assert_allclose(rigged.skin.dense(3), DENSE_WEIGHTS, atol=1e-6)


def test_missing_external_buffer_names_the_file(tmp_path):
    path = write_gltf(tmp_path / "ladder.gltf", build(), embedded=False)
    path.with_suffix(".bin").unlink()
    with pytest.raises(DriveFormatError, match="ladder.gltf.*buffer 0"):
        load_rigged(path)


def test_unweighted_vertices_are_bound_to_their_nearest_joint(tmp_path):
    built = build()
    weights = built.document["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"]
    view = built.document["bufferViews"][built.document["accessors"][weights]["bufferView"]]
    blob = bytearray(built.blob)
    blob[view["byteOffset"]:view["byteOffset"] + 16] = bytes(16)  # vertex 0: all weights zero
    path = write_glb(tmp_path / "ladder.glb", type(built)(built.document, bytes(blob), built.vertices))
    with pytest.warns(UserWarning, match="1 vertices have no skin weight"):
        rigged = load_rigged(path)
    assert rigged.skin.joint_index[0, 0] == 0 and rigged.skin.joint_weight[0, 0] == 1.0


def test_an_unknown_required_extension_is_refused_by_name(tmp_path):
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": ["EXT_made_up"], "extensionsRequired": ["EXT_made_up"],
           "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
           "accessors": [{"componentType": 5126, "count": 3, "type": "VEC3"}]}
    path = tmp_path / "packed.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(DriveFormatError, match="packed.gltf: the file requires extension EXT_made_up, which the "
                                               "importer does not support"):
        load_rigged(path)


def test_files_without_skins_or_with_bad_containers_are_refused(tmp_path):
    built = build()
    doc = json.loads(json.dumps(built.document))
    del doc["skins"], doc["nodes"][5]["skin"]
    with pytest.raises(DriveFormatError, match="no skins"):
        load_rigged(write_glb(tmp_path / "plain.glb", type(built)(doc, built.blob, built.vertices)))
    glb = write_glb(tmp_path / "ladder.glb", built).read_bytes()
    cut = tmp_path / "cut.glb"
    cut.write_bytes(glb[:-7])
    with pytest.raises(DriveFormatError, match="cut.glb: GLB header declares"):
        load_rigged(cut)
    with pytest.raises(DriveFormatError, match="missing.vrm: cannot read"):
        load_rigged(tmp_path / "missing.vrm")


def test_fuzzy_names_read_limb_chains_and_the_spine():
    names = ["pelvis_root", "torso_1", "torso_2", "neck_1", "neck_2", "arm_L_1", "arm_L_2", "arm_L_3",
             "leg_L_1", "leg_L_2", "leg_L_3", "leg_L_4", "leg_R_1"]
    parents = np.array([-1, 0, 1, 2, 3, 2, 5, 6, 0, 8, 9, 10, 0])
    positions = np.arange(len(names) * 3, dtype=float).reshape(-1, 3)
    positions[0] = (positions[8] + positions[12]) / 2  # the pelvis between the upper legs
    got = fuzzy_body_names(names, parents, positions)
    named = {names[j]: v for j, v in got.items()}
    assert named == {
        "pelvis_root": "J_Bip_C_Hips", "torso_1": "J_Bip_C_Spine", "torso_2": "J_Bip_C_Chest",
        "neck_1": "J_Bip_C_Neck", "neck_2": "J_Bip_C_Head", "arm_L_1": "J_Bip_L_UpperArm",
        "arm_L_2": "J_Bip_L_LowerArm", "arm_L_3": "J_Bip_L_Hand", "leg_L_1": "J_Bip_L_UpperLeg",
        "leg_L_2": "J_Bip_L_LowerLeg", "leg_L_3": "J_Bip_L_Foot", "leg_L_4": "J_Bip_L_ToeBase",
        "leg_R_1": "J_Bip_R_UpperLeg"}


def test_fuzzy_hips_is_the_named_hips_when_the_legs_hang_from_a_root():
    # Root at the floor holds both the torso chain (from Hips) and the legs, as Quaternius rigs do
    names = ["Root", "Hips", "Abdomen", "Torso", "Chest", "Neck", "Head", "UpperLeg.L", "LowerLeg.L", "Foot.L",
             "UpperLeg.R", "LowerLeg.R", "Foot.R"]
    parents = np.array([-1, 0, 1, 2, 3, 4, 5, 0, 7, 8, 0, 10, 11])
    positions = np.array([[0, 0, 0], [0, 1.0, 0], [0, 1.1, 0], [0, 1.25, 0], [0, 1.38, 0], [0, 1.5, 0], [0, 1.6, 0],
                          [0.1, 1.0, 0], [0.1, 0.55, 0], [0.1, 0.1, 0], [-0.1, 1.0, 0], [-0.1, 0.55, 0],
                          [-0.1, 0.1, 0]])
    named = {names[j]: v for j, v in fuzzy_body_names(names, parents, positions).items()}
    assert "Root" not in named
    assert {k: named[k] for k in ("Hips", "Abdomen", "Torso", "Chest")} == {
        "Hips": "J_Bip_C_Hips", "Abdomen": "J_Bip_C_Spine", "Torso": "J_Bip_C_Chest", "Chest": "J_Bip_C_UpperChest"}
    assert named["UpperLeg.L"] == "J_Bip_L_UpperLeg" and named["Foot.R"] == "J_Bip_R_Foot"


def test_fuzzy_hands_are_the_palms_of_quaternius_arms():
    # UpperArm -> LowerArm -> Palm -> MiddleHand -> Fingers, Palm -> Thumb1: the palm is the hand
    names = ["Hips", "Torso", "Neck", "Head", "UpperLeg.L", "UpperLeg.R", "Shoulder.L", "UpperArm.L", "LowerArm.L",
             "Palm.L", "MiddleHand.L", "Fingers.L", "Thumb1.L"]
    parents = np.array([-1, 0, 1, 2, 0, 0, 1, 6, 7, 8, 9, 10, 9])
    positions = np.array([[0, 1.0, 0], [0, 1.3, 0], [0, 1.5, 0], [0, 1.6, 0], [0.1, 1.0, 0], [-0.1, 1.0, 0],
                          [0.05, 1.45, 0], [0.15, 1.45, 0], [0.4, 1.45, 0], [0.65, 1.45, 0], [0.72, 1.45, 0],
                          [0.78, 1.45, 0], [0.7, 1.45, 0.03]])
    named = {names[j]: v for j, v in fuzzy_body_names(names, parents, positions).items()}
    assert named["Palm.L"] == "J_Bip_L_Hand" and named["LowerArm.L"] == "J_Bip_L_LowerArm"
    assert not {"MiddleHand.L", "Fingers.L", "Thumb1.L"} & set(named)


def test_fuzzy_names_give_no_hips_to_a_root_at_the_floor():
    # a short-legged mini: the root at the floor holds the legs and the torso, nothing sits at the hips
    names = ["root", "leg-left", "leg-right", "torso", "arm-left", "arm-right", "head"]
    parents = np.array([-1, 0, 0, 0, 3, 3, 3])
    positions = np.array([[0, 0, 0], [0.08, 0.18, 0], [-0.08, 0.18, 0], [0, 0.18, 0], [0.1, 0.29, 0],
                          [-0.1, 0.29, 0], [0, 0.34, 0]])
    named = {names[j]: v for j, v in fuzzy_body_names(names, parents, positions).items()}
    assert "root" not in named and named["torso"] == "J_Bip_C_Spine" and named["head"] == "J_Bip_C_Head"
    assert named["leg-left"] == "J_Bip_L_UpperLeg" and named["arm-right"] == "J_Bip_R_UpperArm"
    positions[0] = [0, 0.17, 0]  # the same rig with its root at the hips names it so
    assert fuzzy_body_names(names, parents, positions)[0] == "J_Bip_C_Hips"


def test_a_rig_whose_legs_end_at_the_feet_is_humanoid(tmp_path):
    rigged = load_rigged(write_glb(tmp_path / "ladder.glb", build()))

    def with_body(names):
        return dataclasses.replace(rigged, skeleton=Skeleton(
            tuple(names), np.array([-1] + [0] * (len(names) - 1)), np.zeros((len(names), 3), np.float32),
            ("body",) * len(names)))

    toeless = [n for n in CORE_BODY_JOINTS if "ToeBase" not in n]
    assert with_body(toeless).humanoid
    assert not with_body([n for n in toeless if n != "J_Bip_C_Neck"]).humanoid


def test_rigged_sample_moves_weights_onto_the_splats(tmp_path):
    path = write_glb(tmp_path / "ladder.glb", build())
    sample = rigged_sample(path, n_splats=500, seed=3)
    assert len(sample.gaussians) == len(sample.skin) == 500
    np.testing.assert_array_equal(sample.skin.points, sample.gaussians.means)
    # on the ladder the weights only depend on height: compare with the rungs' weights interpolated
    height = (sample.gaussians.means[:, 1] - JOINT_WORLD[0, 1]) / 0.5
    rung, frac = np.minimum(height.astype(int), 3), height - np.minimum(height.astype(int), 3)
    rungs = DENSE_WEIGHTS[::2]
    expected = rungs[rung] * (1 - frac[:, None]) + rungs[rung + 1] * frac[:, None]
    np.testing.assert_allclose(sample.skin.dense(3), expected, atol=1e-5)
    again = rigged_sample(path, n_splats=500, seed=3)
    np.testing.assert_array_equal(again.gaussians.means, sample.gaussians.means)


# ----------------------------------------------------------------------------- real files
def _skin_joint_nodes(path: Path) -> set[int]:
    gltf = pygltflib.GLTF2().load_binary(str(path))
    return {j for skin in gltf.skins for j in skin.joints}


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_file_skeleton_weights_and_body(loaded, name):
    joints, missing, naming, _ = REAL_FILES[name]
    rigged = loaded(name)
    assert len(rigged.skeleton) == joints == len(_skin_joint_nodes(RIGGED / name))
    assert rigged.naming == naming
    assert len(rigged.skin) == len(rigged.vertices) > 0
    np.testing.assert_allclose(rigged.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)
    assert set(CORE_BODY_JOINTS) - set(rigged.body_found) == missing
    assert rigged.humanoid == (not missing - set(OPTIONAL_BODY_JOINTS))


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_file_joints_lie_inside_the_mesh(loaded, name):
    rigged = loaded(name)
    lo, hi = rigged.vertices.min(axis=0), rigged.vertices.max(axis=0)
    pad = 0.05 * float((hi - lo).max())
    sk = rigged.skeleton
    # converters add chains of "..._end" bones past the mesh (valid_* heads and toes): not checked
    checked = np.array(["end" not in n.lower() for n in sk.names])
    outside = np.any((sk.positions < lo - pad) | (sk.positions > hi + pad), axis=1) & checked
    assert not outside.any(), [sk.names[i] for i in np.flatnonzero(outside)]


@pytest.mark.parametrize("name", sorted(REAL_FILES))
def test_real_file_facing_is_normalised(loaded, name):
    rule = REAL_FILES[name][3]
    rigged = loaded(name)
    assert rule in rigged.facing_rule
    sk = rigged.skeleton.transformed(rigged.facing_matrix)
    pos = dict(zip(sk.names, sk.positions))
    pairs = [(f"J_Bip_L_{p}", f"J_Bip_R_{p}") for p in ("Hand", "UpperArm", "UpperLeg")]
    sides = [pos[a][0] - pos[b][0] for a, b in pairs if a in pos and b in pos]
    toes = [pos[f"J_Bip_{s}_ToeBase"][2] - pos[f"J_Bip_{s}_Foot"][2] for s in "LR"
            if f"J_Bip_{s}_ToeBase" in pos and f"J_Bip_{s}_Foot" in pos]
    if rule == "kept":
        return
    assert sides and all(d > 0 for d in sides)  # the character's left at +X
    assert all(d > 0 for d in toes)  # toes in front of the feet: facing +Z


def test_per_skin_bind_spaces_line_up(loaded):
    """valid_* store each mesh in its own bind space (dequantised); the eyes must sit on the eye joints."""
    rigged = loaded("valid_Asian_F_1_Casual_plain.glb")
    eye = next(p for p in rigged.parts if p.mesh == 1)  # h_L_eye
    centre = rigged.vertices[eye.vertex_start:eye.vertex_start + eye.vertex_count].mean(axis=0)
    assert np.linalg.norm(centre - rigged.skeleton.positions[rigged.skeleton.index("LeftEye")]) < 0.01


def test_real_vrm_sample_is_coloured_and_normalised(loaded):
    rigged = loaded("godotvrm_Godette_vrm_v4.vrm")
    sample = rigged_sample(rigged, n_splats=4000, seed=0)
    assert sample.textured_parts == len(rigged.parts)
    assert sample.gaussians.base_colors.std(axis=0).max() > 0.05  # textured, not one flat colour
    sk = sample.skeleton
    assert sk.positions[sk.index("J_Bip_L_Hand"), 0] > 0.3 and sk.positions[sk.index("J_Bip_R_Hand"), 0] < -0.3
    hair = sk.group_mask("hair")
    assert hair.sum() == 14
    # splats near the top of the head and on the hair hang on the head or hair joints
    top = sample.gaussians.means[:, 1] > np.quantile(sample.gaussians.means[:, 1], 0.95)
    head_or_hair = hair | np.array([n == "J_Bip_C_Head" for n in sk.names])
    main = sample.skin.joint_index[np.arange(len(sample.skin)), sample.skin.joint_weight.argmax(axis=1)]
    assert head_or_hair[main[top]].mean() > 0.9


# ----------------------------------------------------------------------------- drive import
def test_drive_import_hand_built_glb(tmp_path, capsys):
    src = write_glb(tmp_path / "ladder.glb", build(rotated_bind=True))
    out = tmp_path / "ladder.rig.json"
    assert main(["import", str(src), "-o", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.count("\n") == 0 and "3 joints" in line and "0/22 core body joints" in line and "10 vertices" in line
    rig = read_rig(out)
    assert rig.source == "ladder.glb" and rig.skeleton.names == ("root", "mid", "tip")
    np.testing.assert_allclose(rig.skeleton.positions, JOINT_WORLD, atol=1e-6)
    np.testing.assert_allclose(rig.skin.dense(3), DENSE_WEIGHTS, atol=1e-6)


def test_drive_import_real_vrm_keeps_file_coordinates(tmp_path, capsys):
    src = real_file("madjin_cryptovoxels.vrm")
    out = tmp_path / "crypto.rig.json"
    assert main(["import", str(src), "-o", str(out)]) == 0
    assert "57 joints, 21/22 core body joints (missing J_Bip_C_UpperChest)" in capsys.readouterr().out
    rig = read_rig(out)
    rigged = load_rigged(src)
    np.testing.assert_allclose(rig.skeleton.positions, rigged.skeleton.positions, atol=1e-5)
    np.testing.assert_allclose(rig.skin.points, rigged.vertices, atol=1e-6)
    # VRM 0 faces -Z: in file coordinates the character's left hand is at -X
    assert rig.skeleton.positions[rig.skeleton.index("J_Bip_L_Hand"), 0] < -0.3


def test_drive_import_reports_bad_files(tmp_path, capsys):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"glTF" + bytes(30))
    assert main(["import", str(bad), "-o", str(tmp_path / "x.rig.json")]) == 2
    assert "bad.glb" in capsys.readouterr().err


# ----------------------------------------------------------------------------- malformed input
FUZZ = settings(max_examples=300, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SEED_GLB = {}


def seed_glb(tmp: Path) -> bytes:
    if not SEED_GLB:
        SEED_GLB["data"] = write_glb(tmp / "seed.glb", build(two_sets=True)).read_bytes()
    return SEED_GLB["data"]


def check(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result = load_rigged(path)
        except DriveFormatError as exc:
            assert path.name in str(exc)
            return
        except DriveError:
            return
    assert isinstance(result, RiggedMesh) and len(result.skin) == len(result.vertices)


@FUZZ
@given(data=st.binary(max_size=400), magic=st.booleans())
def test_random_bytes_raise_only_drive_errors(tmp_path, data, magic):
    check(tmp_path / "random.glb", (b"glTF\x02\x00\x00\x00" if magic else b"") + data)


def _chunks(glb: bytes) -> tuple[int, int, int]:
    """(json start, json end, bin start) byte offsets."""
    json_len = struct.unpack_from("<I", glb, 12)[0]
    return 20, 20 + json_len, 20 + json_len + 8


@FUZZ
@given(data=st.data())
def test_mutated_glb_raises_only_drive_errors(tmp_path, data):
    glb = bytearray(seed_glb(tmp_path))
    json_start, json_end, bin_start = _chunks(bytes(glb))
    kind = data.draw(st.sampled_from(["json", "bin", "truncate"]))
    if kind == "truncate":
        del glb[data.draw(st.integers(0, len(glb) - 1)):]
    else:
        lo, hi = (json_start, json_end) if kind == "json" else (bin_start, len(glb))
        for _ in range(data.draw(st.integers(1, 6))):
            glb[data.draw(st.integers(lo, hi - 1))] = data.draw(st.integers(0, 255))
    check(tmp_path / "mutated.glb", bytes(glb))


JSON_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-3, 2**40), st.floats(allow_nan=True),
                        st.text(max_size=5), st.lists(st.integers(-2, 20), max_size=17), st.just({}),
                        st.just([{"node": 99, "bone": "hips"}]))


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


@FUZZ
@given(data=st.data())
def test_mutated_json_fields_raise_only_drive_errors(tmp_path, data):
    built = build(two_sets=True)
    doc = json.loads(json.dumps(built.document))
    doc["extensions"] = {"VRM": {"humanoid": {"humanBones": [{"bone": "hips", "node": 2}]}}}
    paths = [p for p in _paths(doc) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            parent[path[-1]] = copy.deepcopy(data.draw(JSON_VALUES))  # st.just({}) hands out one shared dict
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed this path
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob = built.blob + b"\0" * (-len(built.blob) % 4)
    glb = (struct.pack("<4sII", b"glTF", 2, 28 + len(text) + len(blob)) + struct.pack("<II", len(text), 0x4E4F534A)
           + text + struct.pack("<II", len(blob), 0x004E4942) + blob)
    check(tmp_path / "fields.glb", glb)


@pytest.mark.parametrize("uri", ["../outside.bin", "%2E%2E/outside.bin", "ABSOLUTE", "/dev/zero", "sub"])
def test_a_buffer_uri_outside_the_folder_or_not_a_file_is_refused(tmp_path, uri):
    """A buffer may only name a regular file in the glTF file's own folder: a path out of it
    (relative, %-encoded or absolute), a device or a folder is a one-line error, never read."""
    built = build()
    (tmp_path / "outside.bin").write_bytes(built.blob)
    folder = tmp_path / "model"
    (folder / "sub").mkdir(parents=True)
    path = write_gltf(folder / "char.gltf", built, embedded=False)
    doc = json.loads(path.read_text())
    doc["buffers"][0]["uri"] = str(tmp_path / "outside.bin") if uri == "ABSOLUTE" else uri
    path.write_text(json.dumps(doc))
    with pytest.raises(DriveFormatError, match=r"char.gltf: buffer 0: .*(outside the file's folder|not a regular file)"):
        load_rigged(path)


def test_a_buffer_is_read_up_to_its_byte_length_and_a_data_uri_checked_before_decoding(tmp_path):
    built = build()
    path = write_gltf(tmp_path / "char.gltf", built, embedded=False)
    with open(path.with_suffix(".bin"), "ab") as f:
        f.write(b"\0" * 1_000_000)  # a file longer than the buffer declares: only byteLength is read
    assert len(load_rigged(path).skeleton) > 0
    doc = json.loads(path.read_text())
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + "A" * (8 * doc["buffers"][0]["byteLength"])
    path.write_text(json.dumps(doc))
    with pytest.raises(DriveFormatError, match="char.gltf: buffer 0: the data URI holds more than"):
        load_rigged(path)

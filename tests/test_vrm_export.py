"""VRM 1.0 export: the document against the rig it came from, the round trip through our importer,
refusals, and (when node and the packages are installed) three-vrm and the Khronos validator."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT, shared_file
from drive_core.animation.colliders import body_colliders
from drive_core.animation.springs import find_chains
from drive_core.cli import main
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io.gltf import load_rigged
from drive_core.io.vrm_export import LICENSE_URL, VrmMeta, humanoid_bones
from drive_core.rig import read_rig
from drive_core.skeleton import VRM_HUMANOID, Skeleton
from drive_core.spring_params import default_params
from drive_core.workflows.export import export_vrm
from rigged_fixtures import write_rigged_character

NODE_MODULES = Path(os.environ.get("DRIVE_VRM_CLIENT_MODULES", "/tmp/drive_vrm_client/node_modules"))
CLIENT = REPO_ROOT / "tests" / "vrm_client"


def glb_json(path: Path) -> dict:
    data = path.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    return json.loads(data[20:20 + length])


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("vrm")
    files = write_rigged_character(folder)
    out = folder / "body.vrm"
    info = export_vrm(files.mesh, files.mesh_rig, out, VrmMeta(name="Body", authors=("A. Author",)))
    return files, out, info


def test_the_document_carries_the_rigs_humanoid_springs_and_colliders(synthetic):
    files, out, info = synthetic
    rig = read_rig(files.mesh_rig)
    sk = rig.skeleton
    doc = glb_json(out)
    names = [n.get("name") for n in doc["nodes"]]
    vrm = doc["extensions"]["VRMC_vrm"]
    assert vrm["specVersion"] == "1.0" and vrm["meta"]["licenseUrl"] == LICENSE_URL
    assert vrm["meta"]["name"] == "Body" and vrm["meta"]["authors"] == ["A. Author"]
    bones = {bone: names[entry["node"]] for bone, entry in vrm["humanoid"]["humanBones"].items()}
    assert bones == {vrm_name: vroid for vroid, vrm_name in VRM_HUMANOID.items() if vroid in sk.names}
    springs = doc["extensions"]["VRMC_springBone"]
    chains = find_chains(sk)
    assert len(chains) > 0 and len(springs["springs"]) == len(chains) == info["springs"]
    for chain, spring in zip(chains, springs["springs"]):
        joint_names = [names[j["node"]] for j in spring["joints"]]
        assert joint_names == [sk.names[j] for j in chain.joints] + [sk.names[chain.joints[-1]] + "_tail"]
        p = default_params(chain.group)
        assert spring["joints"][0]["stiffness"] == p.stiffness and spring["joints"][0]["dragForce"] == p.drag
        assert spring["colliderGroups"] == [0]
    assert len(springs["colliders"]) == len(body_colliders(sk)) == info["colliders"]
    assert doc["extensionsUsed"] == ["VRMC_vrm", "VRMC_springBone", "KHR_materials_unlit"]
    assert all("KHR_materials_unlit" in m["extensions"] for m in doc["materials"])


def test_our_importer_reads_the_vrm_back(synthetic):
    files, out, _ = synthetic
    rig = read_rig(files.mesh_rig)
    back = load_rigged(out)
    assert back.naming == "vrm1" and back.skeleton.names == rig.skeleton.names
    # the synthetic character already faces +Z: no turn
    np.testing.assert_allclose(back.skeleton.positions, rig.skeleton.positions, atol=1e-6)
    np.testing.assert_allclose(back.skin.dense(len(rig.skeleton)), rig.skin.dense(len(rig.skeleton)), atol=1e-6)


def test_missing_required_bones_are_named():
    names = ("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Head")
    sk = Skeleton(names, np.array([-1, 0, 1]), np.zeros((3, 3)), ("body",) * 3)
    with pytest.raises(DriveValueError, match=r"lacks the required VRM humanoid bones leftUpperArm, .*rightFoot"):
        humanoid_bones(sk)


def test_a_bone_outside_its_parents_subtree_is_refused(synthetic):
    files, _, _ = synthetic
    sk = read_rig(files.mesh_rig).skeleton
    parents = sk.parents.copy()
    head = sk.names.index("J_Bip_C_Head")
    parents[head] = 0  # the head hangs from the hips, not below its neck
    with pytest.raises(DriveValueError, match="VRM bone head .* does not lie below its parent bone neck"):
        humanoid_bones(Skeleton(sk.names, parents, sk.positions, sk.groups))


def test_bad_licence_values_are_refused():
    with pytest.raises(DriveValueError, match="commercial usage 'sometimes' is not one of"):
        VrmMeta(name="x", commercial_usage="sometimes")
    with pytest.raises(DriveValueError, match="at least one non-empty author"):
        VrmMeta(name="x", authors=(" ",))


def test_cli_writes_a_vrm_and_refuses_a_rig_without_the_bones(tmp_path, capsys):
    files = write_rigged_character(tmp_path)
    out = tmp_path / "cli.vrm"
    assert main(["export", "vrm", str(files.mesh), "--rig", str(files.mesh_rig), "-o", str(out),
                 "--author", "Me", "--commercial-usage", "corporation"]) == 0
    assert glb_json(out)["extensions"]["VRMC_vrm"]["meta"]["commercialUsage"] == "corporation"
    with pytest.raises(DriveFormatError, match="not splats"):
        export_vrm(files.splats, files.splat_rig, tmp_path / "x.vrm")


# ----------------------------------------------------------------------------- shared rigged files
@pytest.fixture(scope="module")
def godette(tmp_path_factory):
    src = shared_file("rigged", "godotvrm_Godette_vrm_v4.vrm")
    folder = tmp_path_factory.mktemp("godette")
    rig = folder / "godette.rig.json"
    assert main(["import", str(src), "-o", str(rig)]) == 0
    out = folder / "godette.vrm"
    info = export_vrm(src, rig, out)
    return src, rig, out, info


def test_a_vrm0_source_is_turned_to_face_plus_z_and_keeps_its_textures(godette):
    src, rig_path, out, info = godette
    assert "turned 180" in info["facing"]
    rig = read_rig(rig_path)
    back = load_rigged(out)
    np.testing.assert_allclose(back.skeleton.positions, rig.skeleton.positions * [-1, 1, -1], atol=1e-6)
    assert back.springs == rig.springs
    doc = glb_json(out)
    assert len(doc["images"]) >= 1 and all(i["mimeType"] == "image/png" for i in doc["images"])
    assert len(doc["meshes"][0]["primitives"]) == len(doc["materials"])


def _node(script: str, *args) -> dict:
    if shutil.which("node") is None or not (NODE_MODULES / "@pixiv" / "three-vrm").is_dir() or not (
            NODE_MODULES / "gltf-validator").is_dir():
        pytest.skip(f"node, three-vrm or gltf-validator under {NODE_MODULES} is missing")
    run = subprocess.run(["node", str(CLIENT / script), str(NODE_MODULES), *map(str, args)], capture_output=True,
                         text=True, timeout=120, check=True)
    return json.loads(run.stdout)


@pytest.mark.parametrize("source", ["synthetic", "godette"])
def test_three_vrm_finds_the_humanoid_and_the_spring_chains(source, synthetic, godette):
    out = synthetic[1] if source == "synthetic" else godette[2]
    rig = read_rig(synthetic[0].mesh_rig if source == "synthetic" else godette[1])
    found = _node("load_vrm.mjs", out)
    assert found["metaVersion"] == "1" and found["warnings"] == []
    expected = {vrm_name: vroid for vroid, vrm_name in VRM_HUMANOID.items() if vroid in rig.skeleton.names}
    assert expected.items() <= found["humanBones"].items()
    chains = [[rig.skeleton.names[j] for j in c.joints] + [rig.skeleton.names[c.joints[-1]] + "_tail"]
              for c in find_chains(rig.skeleton)]
    assert sorted(found["springChains"]) == sorted(chains)
    assert found["springJoints"] == sum(len(c) - 1 for c in chains)


@pytest.mark.parametrize("source", ["synthetic", "godette"])
def test_the_khronos_validator_reports_no_errors_or_warnings(source, synthetic, godette):
    report = _node("validate.mjs", synthetic[1] if source == "synthetic" else godette[2])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]

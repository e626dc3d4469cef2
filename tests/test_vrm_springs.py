"""VRM spring-bone settings: read from VRM 0.x / 1.0 extensions, kept in rig files, used by the clip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import shared_file

from drive_core.spring_params import SpringParams
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io.vrm_springs import vrm_springs
from drive_core.rig import Rig, read_rig, write_rig
from drive_core.skeleton import Skeleton

NAMES = {3: "Hair_A", 4: "Hair_A_end", 7: "Skirt_F"}


def test_vrm0_bone_groups_give_each_root_its_groups_settings():
    ext = {"VRM": {"secondaryAnimation": {"boneGroups": [
        {"stiffiness": 4, "dragForce": 0.1, "gravityPower": 0.2, "gravityDir": {"x": 0, "y": -1, "z": 0},
         "hitRadius": 0.03, "bones": [3, 7]}]}}}
    got = vrm_springs(ext, NAMES)
    assert set(got) == {"Hair_A", "Skirt_F"}
    assert got["Hair_A"] == SpringParams(stiffness=4.0, drag=0.1, gravity_power=0.2, gravity_dir=(0.0, -1.0, 0.0),
                                         hit_radius=0.03)


def test_vrm1_springs_take_their_first_joints_values():
    ext = {"VRMC_springBone": {"springs": [{"joints": [
        {"node": 3, "stiffness": 2.5, "dragForce": 0.3, "gravityPower": 0.0, "gravityDir": [0, 0, -2], "hitRadius": 0.01},
        {"node": 4, "stiffness": 9.0}]}]}}
    got = vrm_springs(ext, NAMES)
    assert list(got) == ["Hair_A"]
    assert got["Hair_A"].stiffness == 2.5 and got["Hair_A"].gravity_dir == (0.0, 0.0, -1.0)


def test_unknown_nodes_and_bad_values_are_skipped_with_a_warning():
    ext = {"VRM": {"secondaryAnimation": {"boneGroups": [
        {"stiffiness": 1, "bones": [99]}, {"stiffiness": -1, "bones": [3]}, {"stiffiness": "x", "bones": [7]}]}}}
    with pytest.warns(UserWarning):
        assert vrm_springs(ext, NAMES) == {}
    assert vrm_springs({}, NAMES) == {} and vrm_springs(None, NAMES) == {}


def _chain() -> Skeleton:
    return Skeleton(("J_Bip_C_Hips", "Hair_A", "Hair_A_end"), np.array([-1, 0, 1]),
                    np.array([[0, 1, 0], [0, 1.5, 0], [0, 1.3, 0]]), ("body", "hair", "hair"))


def test_rig_files_keep_spring_settings(tmp_path):
    springs = {"Hair_A": SpringParams(stiffness=3.0, drag=0.2, gravity_power=0.1, gravity_dir=(0, -1, 0), hit_radius=0.01)}
    write_rig(tmp_path / "a.rig.json", Rig(_chain(), springs=springs))
    assert read_rig(tmp_path / "a.rig.json").springs == springs
    with pytest.raises(DriveValueError, match="Nope"):
        Rig(_chain(), springs={"Nope": springs["Hair_A"]})


@pytest.mark.parametrize("bad", [[1, 2], {"Hair_A": {"stiffness": 1}},
                                 {"Hair_A": {"stiffness": 1, "drag": 2, "gravity_power": 0, "gravity_dir": [0, -1, 0],
                                             "hit_radius": 0}},
                                 {"Hair_A": {"stiffness": 1, "drag": 0, "gravity_power": 0, "gravity_dir": [0, "-1", 0],
                                             "hit_radius": 0}}])
def test_bad_spring_entries_name_the_file(tmp_path, bad):
    path = tmp_path / "b.rig.json"
    write_rig(path, Rig(_chain()))
    doc = json.loads(path.read_text())
    doc["springs"] = bad
    path.write_text(json.dumps(doc))
    with pytest.raises(DriveFormatError, match="b.rig.json"):
        read_rig(path)


def test_stiff_file_settings_hold_a_chain_the_defaults_let_sag():
    """Godette's hair buns: stiffness 4 in the file. Over a walk they stay nearer their rest
    direction than with the hair defaults."""
    from drive_core.workflows.character import clip_for_rig
    from drive_core.pose import skinning_matrices
    from drive_core.io.gltf import load_rigged
    from drive_core.resources import asset_path

    rigged = load_rigged(shared_file("rigged", "godotvrm_Godette_vrm_v4.vrm"))
    assert rigged.springs["HairBall_L"].stiffness == 4.0
    sk = rigged.skeleton
    walk = asset_path("motions", "walk.bvh")
    end, head = sk.index("HairBall_L_End"), sk.index("J_Bip_C_Head")

    def drift(springs):
        m = clip_for_rig(sk, walk, fps=24, points=rigged.skin.points, springs=springs)
        mats = skinning_matrices(m, sk)
        rel = [np.linalg.inv(mats[t, head])[:3] @ mats[t, end] @ np.append(sk.positions[end], 1) for t in (0, -1)]
        return np.linalg.norm(rel[1] - rel[0])

    assert drift(rigged.springs) < 0.5 * drift(None)

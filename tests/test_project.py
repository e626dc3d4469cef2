"""`.drive` project files (app/project.py): round trip, broken files, moved sources, recovery, and
AppState's snapshot / open."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from app.project import (Project, ProjectFileError, SourceInfo, clear_recovery, find_recovery, load_project,
                         recovery_path, save_project, write_recovery)
from app.state import AppState
from drive_core.spring_params import SpringParams
from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io import save_gaussians
from drive_core.rig import Rig
from test_editing import nearest_two_skin, vroid_skeleton

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def state_dir(tmp_path, monkeypatch) -> Path:
    folder = tmp_path / "state"
    monkeypatch.setenv("DRIVE_STUDIO_STATE_DIR", str(folder))
    return folder


def character(n: int = 300) -> tuple[Gaussians, Rig]:
    sk = vroid_skeleton()
    skin = nearest_two_skin(sk, n=n)
    g = Gaussians.from_activated(skin.points, np.full((n, 3), 0.01), np.tile([1.0, 0, 0, 0], (n, 1)), np.full(n, 0.9),
                                 colors=np.full((n, 3), 0.5))
    return g, Rig(sk, skin, "char.ply", {"J_Sec_Hair1_01": SpringParams(stiffness=0.3, gravity_dir=(0.0, 0.0, -2.0))})


def a_project(folder: Path) -> Project:
    """A project whose source file (char.ply) is under folder/src."""
    g, rig = character()
    source = folder / "src" / "char.ply"
    source.parent.mkdir(parents=True, exist_ok=True)
    save_gaussians(source, g)
    turn = np.eye(4)
    turn[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    return Project(SourceInfo.of(source), turn, rig, True, folder / "walk.bvh",
                   {"target": [0.0, 1.0, 0.0], "distance": 3.5, "yaw": 0.4, "pitch": -0.1, "fov": 45.0})


def assert_same(a: Project, b: Project) -> None:
    assert a.source == b.source
    np.testing.assert_array_equal(a.orientation, b.orientation)
    assert a.skin_stale == b.skin_stale and a.motion == b.motion and a.camera == b.camera
    sa, sb = a.rig.skeleton, b.rig.skeleton
    assert sa.names == sb.names and sa.groups == sb.groups and a.rig.source == b.rig.source
    np.testing.assert_array_equal(sa.parents, sb.parents)
    np.testing.assert_array_equal(sa.positions, sb.positions)
    for key in ("points", "joint_index", "joint_weight"):
        np.testing.assert_array_equal(getattr(a.rig.skin, key), getattr(b.rig.skin, key))
    assert a.rig.springs == b.rig.springs


def test_round_trip_keeps_every_field(tmp_path):
    project = a_project(tmp_path)
    path = save_project(tmp_path / "work", project)
    assert path == tmp_path / "work.drive" and (tmp_path / "work.drive.npz").is_file()
    doc = json.loads(path.read_text())
    assert doc["format"] == "drive-project" and doc["version"] == 1
    assert doc["source"]["relative"] == str(Path("src") / "char.ply") and doc["source"]["size"] == project.source.size
    back = load_project(path)
    assert_same(back, project)
    assert back.path == path and not (back.source_missing or back.source_changed or back.recovered)
    assert back.rig.springs["J_Sec_Hair1_01"].gravity_dir == (0.0, 0.0, -1.0)


def test_a_project_without_a_rig_or_motion(tmp_path):
    project = Project(a_project(tmp_path).source)
    back = load_project(save_project(tmp_path / "bare.drive", project))
    assert back.rig is None and back.motion is None and back.camera == {}
    np.testing.assert_array_equal(back.orientation, np.eye(4))


def test_broken_files_raise_errors_naming_the_file(tmp_path):
    path = save_project(tmp_path / "work.drive", a_project(tmp_path))
    text = path.read_text()
    npz = tmp_path / "work.drive.npz"
    good_npz = npz.read_bytes()

    path.write_text(text[: len(text) // 2])
    with pytest.raises(ProjectFileError, match="work.drive: not valid JSON") as caught:
        load_project(path)
    assert isinstance(caught.value, DriveValueError) and isinstance(caught.value, DriveFormatError)
    assert caught.value.path == str(path)

    path.write_text(text)
    npz.write_bytes(good_npz[: len(good_npz) // 2])
    with pytest.raises(ProjectFileError, match="work.drive.npz: does not belong to work.drive") as caught:
        load_project(path)
    assert caught.value.path == str(npz)
    npz.write_bytes(good_npz)

    doc = json.loads(text)
    for change, match in (({"version": 7}, "unsupported project version 7"), ({"format": "x"}, "not a DRiVE project"),
                          ({"camera": 3}, '"camera" must be an object'), ({"orientation": [[1, 2]]}, "orientation"),
                          ({"rig": {**doc["rig"], "joints": [{"name": "a"}]}}, r"rig: joint 0 \(a\): parent must be an integer")):
        path.write_text(json.dumps({**doc, **change}))
        with pytest.raises(ProjectFileError, match=match) as caught:
            load_project(path)
        assert str(path) in str(caught.value)
    path.write_text(json.dumps({k: v for k, v in doc.items() if k not in ("rig", "camera")}))
    with pytest.raises(ProjectFileError, match="missing 'rig', 'camera'"):
        load_project(path)
    with pytest.raises(ProjectFileError, match="cannot read"):
        load_project(tmp_path / "absent.drive")


def test_a_moved_source_is_found_and_a_changed_one_flagged(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    project = a_project(a)
    save_project(a / "work.drive", project)
    # the whole folder moved: found relative to the project file
    shutil.move(a, b)
    back = load_project(b / "work.drive")
    assert back.source.path == b / "src" / "char.ply" and not back.source_missing and not back.source_changed
    # the source put beside the project
    (b / "src" / "char.ply").rename(b / "char.ply")
    back = load_project(b / "work.drive")
    assert back.source.path == b / "char.ply" and not back.source_changed
    # nowhere to be found
    (b / "char.ply").rename(tmp_path / "elsewhere.ply")
    lost = load_project(b / "work.drive")
    assert lost.source_missing and lost.source.path == a / "src" / "char.ply"
    state = AppState()
    with pytest.raises(DriveValueError, match="missing"):
        state.open_project(lost)
    assert state.document is None
    found = lost.with_source(tmp_path / "elsewhere.ply")
    assert not found.source_missing and not found.source_changed and found.source.sha256 == project.source.sha256
    # another file under the same name: found, flagged
    other = tmp_path / "other.ply"
    g, _ = character(400)
    save_gaussians(other, g)
    shutil.copy(other, b / "char.ply")
    changed = load_project(b / "work.drive")
    assert changed.source.path == b / "char.ply" and changed.source_changed and not changed.source_missing
    assert lost.with_source(other).source_changed
    with pytest.raises(DriveValueError, match="cannot read"):
        lost.with_source(tmp_path / "nothing.ply")


def test_recovery_is_found_after_a_crash_and_not_after_a_clean_exit(tmp_path, state_dir):
    project = a_project(tmp_path)
    assert find_recovery() is None
    saved = save_project(tmp_path / "work.drive", project)
    named = dataclasses.replace(project, path=saved)
    written = write_recovery(named)
    assert written == recovery_path(saved) and written.parent.parent == state_dir
    assert find_recovery() == written  # no clean-exit marker: the studio crashed
    back = load_project(written)
    assert back.recovered and back.path == saved  # saving goes to the real project
    assert_same(back, named)
    clear_recovery()
    assert find_recovery() is None and not written.exists()
    untitled = write_recovery(project)  # unsaved work, after the clean exit
    assert untitled == recovery_path(None) and find_recovery() == untitled
    back = load_project(untitled)
    assert back.recovered and back.path is None and back.source.path == project.source.path


def test_state_snapshot_save_and_open_restore_the_work(tmp_path):
    project = a_project(tmp_path)
    state = AppState()
    state.open_project(project)
    assert state.rig_revision == 1 and state.editor.skin_stale and not state.modified
    np.testing.assert_array_equal(state.document.orientation, project.orientation)
    state.edit("move", 1, (0.0, 1.02, 0.0))
    state.edit("set_spring_params", 25, SpringParams(stiffness=2.0))
    assert state.modified
    path = state.save_project(tmp_path / "work", {"yaw": 1.0}, tmp_path / "walk.bvh")
    assert state.project_path == path and not state.modified and "Saved" in state.status

    again = AppState()
    again.open_project(load_project(path))
    assert again.project_path == path and again.editor.spring_params(27) == SpringParams(stiffness=2.0)
    np.testing.assert_array_equal(again.rig.skeleton.positions, state.rig.skeleton.positions)
    np.testing.assert_array_equal(again.rig.skin.joint_index, state.rig.skin.joint_index)
    snap = again.project_snapshot({"yaw": 1.0}, tmp_path / "walk.bvh")
    assert snap.source == SourceInfo.of(project.source.path) and snap.path == path and snap.skin_stale

    # a project whose rig does not skin its source keeps the current work
    short = Project(project.source, rig=Rig(project.rig.skeleton, nearest_two_skin(project.rig.skeleton, n=5)))
    rig, document = again.rig, again.document
    with pytest.raises(DriveError, match="skins 5 points"):
        again.open_project(short)
    assert again.rig is rig and again.document is document
    with pytest.raises(DriveValueError, match="open a file"):
        AppState().project_snapshot({}, None)

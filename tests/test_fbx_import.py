"""FBX files through assimp (drive_core.io.fbx): a hand-written ASCII FBX's skeleton, weights and
surface come through `load_rigged`, `load_gaussians` and `drive import` as its glTF twin's do;
files that are not FBX, do not convert, or meet no assimp give one line naming them."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from drive_core.cli import main
from drive_core.errors import DriveFormatError
from drive_core.io import load_gaussians
from drive_core.io import fbx
from drive_core.io.gltf import load_rigged
from drive_core.rig import read_rig
from fbx_builder import JOINT_NAMES, write_fbx
from skinned_gltf_builder import DENSE_WEIGHTS, JOINT_WORLD, VERTICES

needs_assimp = pytest.mark.skipif(not fbx.assimp_available(), reason="the assimp tool is not installed "
                                                                    f"(apt-get install {fbx.ASSIMP_PACKAGE})")


def _matched_rows(points: np.ndarray) -> np.ndarray:
    """(len(points),) the VERTICES row each point equals (the converter may reorder or split vertices)."""
    gap = np.linalg.norm(points[:, None, :] - VERTICES[None, :, :], axis=2)
    assert gap.min(axis=1).max() < 1e-5, "a vertex moved"
    return gap.argmin(axis=1)


@needs_assimp
def test_fbx_skeleton_weights_and_vertices_come_through(tmp_path):
    rigged = load_rigged(write_fbx(tmp_path / "ladder.fbx"))
    assert rigged.skeleton.names == JOINT_NAMES
    assert list(rigged.skeleton.parents) == [-1, 0, 1]
    np.testing.assert_allclose(rigged.skeleton.positions, JOINT_WORLD, atol=1e-5)
    rows = _matched_rows(rigged.vertices)
    assert set(rows) == set(range(len(VERTICES)))
    np.testing.assert_allclose(rigged.skin.dense(3), DENSE_WEIGHTS[rows], atol=1e-5)
    assert rigged.path.endswith("ladder.fbx")


@needs_assimp
@pytest.mark.parametrize("skinned", [True, False])
def test_fbx_is_sampled_on_its_surface(tmp_path, skinned):
    g = load_gaussians(write_fbx(tmp_path / "ladder.fbx", skinned=skinned), n_splats=400)
    assert len(g) == 400
    lo, hi = VERTICES.min(axis=0), VERTICES.max(axis=0)
    assert np.all(g.means >= lo - 1e-4) and np.all(g.means <= hi + 1e-4)
    # area-uniform on the 0.2 x 2 strip: about as many splats below y = 1 as above
    assert abs(np.mean(g.means[:, 1] < 1.0) - 0.5) < 0.1


@needs_assimp
def test_drive_import_reads_an_fbx(tmp_path, capsys):
    out = tmp_path / "ladder.rig.json"
    assert main(["import", str(write_fbx(tmp_path / "ladder.fbx")), "-o", str(out)]) == 0
    assert "3 joints" in capsys.readouterr().out
    rig = read_rig(out)
    assert rig.source == "ladder.fbx"
    np.testing.assert_allclose(rig.skeleton.positions, JOINT_WORLD, atol=1e-5)


def _refused(tmp_path, capsys, name: str, data: bytes) -> str:
    """`drive import` of a file holding `data`: exit 2, nothing written, one line naming it."""
    bad, out = tmp_path / name, tmp_path / "x.rig.json"
    bad.write_bytes(data)
    assert main(["import", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert name in err and "\n" not in err
    assert not out.exists() and not out.with_suffix(".npz").exists()
    return err


def test_a_file_that_is_not_fbx_is_refused_by_name(tmp_path, capsys):
    assert "not an FBX file" in _refused(tmp_path, capsys, "notes.fbx", b"just some text\n" * 10)


@needs_assimp
def test_a_truncated_fbx_is_refused_by_name(tmp_path, capsys):
    text = write_fbx(tmp_path / "whole.fbx").read_bytes()
    assert "assimp could not convert it" in _refused(tmp_path, capsys, "cut.fbx", text[: len(text) // 2])


def test_a_missing_assimp_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(DriveFormatError, match="apt-get install assimp-utils") as caught:
        load_rigged(write_fbx(tmp_path / "ladder.fbx"))
    assert caught.value.path.endswith("ladder.fbx")

"""The studio's document state and background loader, without a window."""

import time
from pathlib import Path

import numpy as np
import pytest

from app.loader import BackgroundLoader
from app.state import AppState
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians


def blob(n=50):
    rng = np.random.default_rng(0)
    return Gaussians.from_activated(rng.normal(size=(n, 3)), np.full((n, 3), 0.02), np.tile([1.0, 0, 0, 0], (n, 1)),
                                    np.full(n, 0.9), colors=np.full((n, 3), 0.5))


def test_rotations_compose_and_reset_and_always_start_from_the_file():
    state = AppState()
    g = blob()
    state.open_document(Path("a.ply"), g)
    rev = state.revision
    for _ in range(4):
        state.rotate("X", 90)
    assert state.revision == rev + 4
    np.testing.assert_allclose(state.document.orientation, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(state.document.gaussians.means, g.means, atol=1e-5)
    state.rotate("Z", 90)
    np.testing.assert_allclose(state.document.gaussians.means[:, 1], g.means[:, 0], atol=1e-5)
    state.reset_orientation()
    np.testing.assert_array_equal(state.document.gaussians.means, g.means)


def test_an_empty_file_keeps_the_current_document():
    state = AppState()
    state.open_document(Path("a.ply"), blob())
    with pytest.raises(DriveValueError):
        state.open_document(Path("empty.ply"), blob().subset(slice(0, 0)))
    assert state.document.source == Path("a.ply")


def wait(loader):
    deadline = time.time() + 10
    while time.time() < deadline:
        result = loader.poll()
        if result is not None:
            return result
        time.sleep(0.01)
    raise AssertionError("load did not finish")


def test_background_loader_returns_gaussians_or_the_error_message():
    def read(path):
        if path.name == "bad.ply":
            raise DriveFormatError(path, "truncated")
        return blob(7)

    loader = BackgroundLoader(read)
    assert loader.start("good.ply") and not loader.start("other.ply")  # one load at a time
    ok = wait(loader)
    assert len(ok.gaussians) == 7 and ok.error is None
    loader.start("bad.ply")
    bad = wait(loader)
    assert bad.gaussians is None and "bad.ply: truncated" in bad.error
    assert loader.poll() is None and not loader.busy
    loader.shutdown()


def test_rig_must_skin_the_open_splats_and_a_new_document_drops_it(tmp_path):
    from rigged_fixtures import write_rigged_character

    from app.state import AppState
    from drive_core.errors import DriveError
    from drive_core.io import load_gaussians

    files = write_rigged_character(tmp_path)
    state = AppState()
    with pytest.raises(DriveError):
        state.load_rig(files.splat_rig)  # nothing open yet
    state.open_document(files.splats, load_gaussians(files.splats))
    with pytest.raises(DriveError, match="skins"):
        state.load_rig(files.mesh_rig)  # the mesh's rig: a different count
    assert state.rig is None and state.document.source == files.splats
    state.load_rig(files.splat_rig)
    assert state.rig is not None and state.rig_path == files.splat_rig
    rev = state.rig_revision
    state.open_document(files.splats, load_gaussians(files.splats))
    assert state.rig is None and state.rig_revision == rev + 1


def test_playback_advances_loops_pauses_seeks_and_resets():
    from app.playback import BakedClip, Playback

    clip = BakedClip(Path("x.bvh"), np.tile(np.eye(4, dtype=np.float32), (10, 3, 1, 1)), 10.0)
    pb = Playback()
    assert pb.pose_key is None and pb.matrices() is None
    pb.set_clip(clip)
    assert pb.pose_key is not None and pb.frame == 0
    pb.advance(0.5)
    assert pb.frame == 0  # paused
    pb.play()
    pb.advance(0.35)
    assert pb.frame == 3
    pb.advance(0.8)  # past the end: loops
    assert pb.frame == 1
    pb.loop = False
    pb.advance(5.0)
    assert pb.frame == 9 and not pb.playing
    pb.seek(4)
    assert pb.frame == 4
    pb.set_speed(10)
    assert pb.speed == 2.0
    pb.reset()
    assert pb.pose_key is None and not pb.playing
    turn = np.diag([1.0, -1.0, -1.0, 1.0])  # 180° about X
    pb.seek(2)
    np.testing.assert_allclose(pb.matrices(turn), np.tile(np.eye(4), (3, 1, 1)), atol=1e-6)

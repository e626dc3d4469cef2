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


# ---------------------------------------------------------------------- predicted rigs (no GL, no torch)
def studio_frame_rig(shown: Gaussians):
    """What a rigger returns for `shown` (studio frame): joints at some of the shown splats,
    every splat skinned to its nearest joint."""
    from drive_core.rig import Rig, SkinWeights
    from drive_core.skeleton import Skeleton

    picks = [0, 10, 20]
    sk = Skeleton(("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Sec_Hair1_01"), np.array([-1, 0, 1]),
                  shown.means[picks], ("body", "body", "hair"))
    nearest = np.linalg.norm(shown.means[:, None] - sk.positions[None], axis=2).argmin(axis=1)
    index = np.zeros((len(shown), 4), dtype=np.int32)
    weight = np.zeros((len(shown), 4), dtype=np.float32)
    index[:, 0], weight[:, 0] = nearest, 1.0
    return Rig(sk, SkinWeights(shown.means, index, weight)), picks


def test_a_predicted_rig_goes_back_to_the_files_frame_after_an_orientation_change():
    state = AppState()
    g = blob()
    state.open_document(Path("a.ply"), g)
    state.rotate("X", 90)
    state.rotate("Y", -90)
    request = state.rig_request(steps=7, seed=3)
    assert request.gaussians is state.document.gaussians and (request.steps, request.seed) == (7, 3)
    rig, picks = studio_frame_rig(request.gaussians)
    rev = state.rig_revision

    assert state.accept_predicted_rig(request, rig, {"body joints": 0.5}, ["unsure"], load_seconds=1.0)
    assert state.rig_revision == rev + 1 and state.rig_path is None
    # joints at the picked splats' positions in the file, the skin over the file's own means
    np.testing.assert_allclose(state.rig.skeleton.positions, g.means[picks], atol=1e-5)
    np.testing.assert_array_equal(state.rig.skin.points, g.means)
    np.testing.assert_array_equal(state.rig.skin.joint_index, rig.skin.joint_index)
    assert state.rig_info.seed == 3 and state.rig_info.warnings == ("unsure",)
    assert state.rig_info.timings == {"body joints": 0.5}
    # playback maps it forward again: the shown skeleton sits on the shown splats
    shown = state.rig.skeleton.transformed(state.document.orientation)
    np.testing.assert_allclose(shown.positions, state.document.gaussians.means[picks], atol=1e-5)


def test_turning_the_document_while_rigging_keeps_the_result_in_the_files_frame():
    state = AppState()
    g = blob()
    state.open_document(Path("a.ply"), g)
    state.rotate("Z", 90)
    request = state.rig_request(10, 0)
    rig, picks = studio_frame_rig(request.gaussians)
    state.rotate("X", 90)  # the user turns the view before the result arrives
    assert state.accept_predicted_rig(request, rig)
    np.testing.assert_allclose(state.rig.skeleton.positions, g.means[picks], atol=1e-5)


def test_a_result_for_a_file_no_longer_open_is_discarded():
    state = AppState()
    state.open_document(Path("a.ply"), blob())
    request = state.rig_request(10, 0)
    rig, _ = studio_frame_rig(request.gaussians)
    state.open_document(Path("b.ply"), blob())  # another file while the worker runs
    rev = state.rig_revision
    assert not state.accept_predicted_rig(request, rig)
    assert state.rig is None and state.rig_revision == rev and "Discarded" in state.status


class FakeRigger:
    """Fails for seed 1; seed 2 waits at its first stage until cancelled (it runs in the rigging
    process, which imports it from here)."""

    def rig(self, gaussians, steps, seed, progress):
        from drive_core.errors import DriveError

        if seed == 1:
            raise DriveError("the model files are broken")
        while progress("orientation", 0.125) is not False:
            time.sleep(0.01)


def test_a_failed_or_cancelled_prediction_keeps_the_previous_rig():
    from app.rigging import RigJob

    state = AppState()
    state.open_document(Path("a.ply"), blob())
    first = state.rig_request(10, 0)
    state.accept_predicted_rig(first, studio_frame_rig(first.gaussians)[0])
    kept, kept_rev, kept_info = state.rig, state.rig_revision, state.rig_info

    job = RigJob(load=FakeRigger)

    def finish():
        deadline = time.time() + 60  # the first run starts the rigging process
        while time.time() < deadline:
            done = job.poll()
            if done is not None:
                return done
            time.sleep(0.01)
        raise AssertionError("rigging did not finish")

    assert job.start(state.rig_request(10, 1)) and not job.start(state.rig_request(10, 5))  # one at a time
    failed = finish()
    assert failed.outcome is None and "broken" in failed.error
    state.report_error(f"Rigging failed: {failed.error}", "Cannot rig")  # what the studio does with it
    assert state.rig is kept and state.rig_revision == kept_rev and state.rig_info is kept_info
    assert state.error_title == "Cannot rig" and "broken" in state.error

    assert job.start(state.rig_request(10, 2))
    deadline = time.time() + 10
    while job.progress[0] != "views" and time.time() < deadline:  # the stage after "orientation" runs
        time.sleep(0.01)
    assert job.progress == ("views", 0.125)
    job.cancel()
    cancelled = finish()
    assert cancelled.error is None and cancelled.outcome.cancelled and cancelled.outcome.result is None
    assert state.rig is kept and state.rig_revision == kept_rev
    job.shutdown()


def test_save_rig_writes_the_predicted_rig(tmp_path):
    from drive_core.errors import DriveError
    from drive_core.rig import read_rig

    state = AppState()
    with pytest.raises(DriveError):
        state.save_rig(tmp_path / "none.rig.json")
    g = blob()
    state.open_document(Path("a.ply"), g)
    state.rotate("X", 90)
    request = state.rig_request(10, 0)
    state.accept_predicted_rig(request, studio_frame_rig(request.gaussians)[0])
    saved = state.save_rig(tmp_path / "pred")  # the suffix is added
    assert saved == tmp_path / "pred.rig.json" and state.rig_path == saved
    back = read_rig(saved)
    np.testing.assert_allclose(back.skeleton.positions, state.rig.skeleton.positions, atol=1e-5)
    np.testing.assert_array_equal(back.skin.points, g.means)


def test_document_state_selects_edits_and_tells_the_studio(tmp_path):
    """DocumentState: the selection follows edits, undo and a new rig; refused edits show the
    error; the studio hears of reveals, replaced rigs and history moves."""
    from rigged_fixtures import write_rigged_character

    from app.document_state import DocumentState
    from drive_core.io import load_gaussians

    files = write_rigged_character(tmp_path)
    heard: list = []
    state = AppState()
    doc = DocumentState(state, reveal=lambda j: heard.append(("reveal", j)),
                        rig_replaced=lambda: heard.append("rig"), history_moved=lambda: heard.append("history"))
    state.open_document(files.splats, load_gaussians(files.splats))
    doc.load_rig(tmp_path / "missing.rig.json")
    assert state.error is not None and state.rig is None and heard == []  # refused: nothing replaced
    state.clear_error()
    doc.load_rig(files.splat_rig)
    assert heard == ["rig"] and doc.overlay_skeleton() is doc.overlay_skeleton()  # cached
    sk = doc.skeleton()
    head = sk.index("J_Bip_C_Head")
    doc.select(head)
    doc.select(len(sk) + 5)  # out of range: no selection
    assert doc.selected_joint is None and heard[-2:] == [("reveal", head), ("reveal", None)]
    doc.select(head)
    doc.add_child(head)
    child = doc.selected_joint
    assert len(doc.skeleton()) == len(sk) + 1 and doc.skeleton().parents[child] == head
    assert doc.undo_label() is not None and doc.redo_label() is None
    doc.undo()
    assert heard[-1] == "history" and doc.selected_joint is None  # the added joint is gone
    assert len(doc.skeleton()) == len(sk) and doc.redo_label() is not None
    assert not doc.edit("rename", head, "J_Bip_C_Neck")  # a name taken: refused, shown
    assert state.error is not None and state.error_title == "Cannot edit the rig"
    doc.select(head)
    doc.rig_replaced()
    assert doc.selected_joint is None and heard[-1] == "rig"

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
    process, which imports it from here, and makes one per predictor)."""

    def __init__(self, predictor: str):
        self.predictor = predictor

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


# ---------------------------------------------------------------------- density and re-sampling (no model)
#: Hand-made consensus clusters: six hair (p 1, .9, .75, .5, .25, .1) and three cloth (p .95, .6,
#: .3). The expected-IoU choice keeps p >= 0.5 (tau0 = 0.5); below D = 0.5 the threshold is
#: 0.5 + 0.5 (1 - 2D), above it 1 - D (docs/method.md), so (hair, cloth) kept:
#: D 0 -> (1, 0); 0.2 (tau .8) -> (2, 1); 0.5 -> (4, 2); 0.8 (tau .2) -> (5, 3); 1 -> (6, 3).
HAIR_P, CLOTH_P = (1.0, 0.9, 0.75, 0.5, 0.25, 0.1), (0.95, 0.6, 0.3)
SECONDARY_BY_DENSITY = {0.0: (1, 0), 0.2: (2, 1), 0.5: (4, 2), 0.8: (5, 3), 1.0: (6, 3)}


def hand_made_samples():
    """(character Gaussians (file frame), SecondarySamples decoding into the file frame): the
    synthetic character's body joints, the clusters above near its head and hips."""
    from drive_core.data.synthetic import generate_character
    from drive_core.rigging.consensus import Clusters
    from drive_core.rigging.decoding import SecondarySamples
    from drive_core.skeleton import BODY_JOINTS

    character = generate_character(11, n_splats=400)
    sk = character.skeleton
    body = sk.positions[[sk.index(n) for n in BODY_JOINTS]].astype(np.float32)
    head, hips = body[BODY_JOINTS.index("J_Bip_C_Head")], body[0]
    hair = head + np.array([[0.08 * i - 0.2, -0.05, -0.1] for i in range(len(HAIR_P))])
    cloth = hips + np.array([[0.1 * i - 0.1, -0.1, 0.12] for i in range(len(CLOTH_P))])
    n = len(HAIR_P) + len(CLOTH_P)
    clusters = Clusters(np.vstack([hair, cloth]), np.array(HAIR_P + CLOTH_P), np.array([0] * 6 + [1] * 3),
                        np.ones(n, bool)).subset(np.ones(n, bool))  # the expected-IoU choice made
    assert clusters.chosen.tolist() == [p >= 0.5 for p in HAIR_P + CLOTH_P]
    points = character.gaussians.means[:300].astype(np.float32)
    flow = np.tile(np.float32([0.0, 0.05, 0.0]), (len(points), 1))  # toward the parent: up
    return character.gaussians, SecondarySamples(np.zeros((1, 4, 4), np.float32), np.zeros((1, 4), np.int64),
                                                 clusters, body, points, flow, np.eye(4))


def nearest_skin(skeleton, means):
    from drive_core.rig import SkinWeights

    index = np.zeros((len(means), 4), np.int32)
    index[:, 0] = np.linalg.norm(means[:, None] - skeleton.positions[None], axis=2).argmin(axis=1)
    weight = np.zeros((len(means), 4), np.float32)
    weight[:, 0] = 1.0
    return SkinWeights(means, index, weight)


class FinishedJob:
    """A RigJob stand-in whose run has finished with `done` (a RigDone), handed over once."""

    def __init__(self):
        self.done, self.request, self.busy, self.cancelling, self.started = None, None, False, False, []

    def start(self, request):
        self.started.append(request)
        return True

    def poll(self):
        done, self.done = self.done, None
        return done


def predicted(state, prediction, request, samples_studio, seed_shift=0.0):
    """Hand `prediction` the rig a rigger would return for `request`: its samples (studio frame)
    decoded at the default density, skinned to the nearest joint."""
    from app.rig_worker import PredictedRig
    from app.rigging import RigDone, RigOutcome
    from drive_core.rig import Rig
    from drive_core.rigging.decoding import decode

    skeleton = decode(samples_studio)
    rig = Rig(skeleton, nearest_skin(skeleton, request.gaussians.means))
    prediction.job.done = RigDone(RigOutcome(request, PredictedRig(rig, {"bones": 0.01}, (), samples_studio), False),
                                  None, 0.1)
    prediction.take_result()


def secondary_counts(skeleton):
    return skeleton.groups.count("hair"), skeleton.groups.count("cloth")


def density_studio(rotate=True):
    from app.document_state import DocumentState
    from app.rig_prediction import RigPrediction

    g, samples = hand_made_samples()
    state = AppState()
    state.open_document(Path("c.ply"), g)
    if rotate:
        state.rotate("X", 90)
        state.rotate("Y", 90)
    doc = DocumentState(state, reveal=lambda j: None, rig_replaced=lambda: None, history_moved=lambda: None)
    prediction = RigPrediction(doc)
    prediction.job = FinishedJob()
    request = state.rig_request(0, 0)
    predicted(state, prediction, request, samples.in_frame(state.document.orientation))
    return state, doc, prediction, samples


def test_the_density_slider_redecodes_the_cached_samples_one_undo_step_per_drag():
    from drive_core.rigging.decoding import decode

    state, doc, prediction, samples = density_studio()
    assert state.rig_info.samples is not None and prediction.density_source() is not None
    predicted_rig = state.rig
    assert secondary_counts(state.rig.skeleton) == SECONDARY_BY_DENSITY[0.5]
    # the samples came back to the file's frame: they decode where the rig is
    np.testing.assert_allclose(decode(state.rig_info.samples).positions, state.rig.skeleton.positions, atol=1e-5)
    history = []
    for density, counts in SECONDARY_BY_DENSITY.items():
        prediction.set_density(density)
        assert secondary_counts(state.rig.skeleton) == counts, density
        assert prediction.redecode_ms is not None and "re-decoded in" in state.status
        history.append(state.rig)
    # each change is one step, the skin carried over (indices valid) and stale until recomputed
    assert state.editor.skin_stale and state.rig.skin.joint_index.max() < len(state.rig.skeleton)
    np.testing.assert_allclose(state.rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-6)
    assert state.skin_request() is not None
    for before in reversed(history[:-1]):
        assert doc.undo_label() == "Secondary density"
        doc.undo()
        assert state.rig.skeleton is before.skeleton
        prediction.take_result()  # the sliders follow the history
    doc.undo()  # back to the prediction itself
    assert state.rig is predicted_rig and prediction.density.overall == 0.0  # the last step undone
    prediction.take_result()
    assert prediction.density.overall == 0.5
    # a drag (changes merged into one step) from 0.5 to 0 and to 1 is one undo step
    for density in (0.3, 0.1, 0.0, 1.0):
        prediction.set_density(density, merge=density != 0.3)
    assert secondary_counts(state.rig.skeleton) == SECONDARY_BY_DENSITY[1.0]
    doc.undo()
    assert state.rig is predicted_rig
    prediction.take_result()  # a frame: the sliders back at 0.5
    # per group: hair strict, cloth as it was
    prediction.set_density(0.0, "hair")
    assert secondary_counts(state.rig.skeleton) == (1, 2)
    assert prediction.density.of("hair") == 0.0 and prediction.density.of("cloth") == 0.5


def test_joints_edited_by_hand_stay_through_every_density_change():
    state, doc, prediction, _ = density_studio()
    sk = state.rig.skeleton
    hair = next(i for i, g in enumerate(sk.groups) if g == "hair")
    name = sk.names[hair]
    target = sk.positions[hair] + np.float32([0.0, 0.0, 0.05])
    doc.edit("move", hair, target)
    head = sk.index("J_Bip_C_Head")
    doc.edit("move", head, sk.positions[head] + np.float32([0.01, 0.0, 0.0]))
    moved_head = state.rig.skeleton.positions[head].copy()
    for density in (0.0, 1.0, 0.2, 0.8):
        prediction.set_density(density)
        out = state.rig.skeleton
        np.testing.assert_array_equal(out.positions[out.index(name)], target)
        np.testing.assert_array_equal(out.positions[out.index("J_Bip_C_Head")], moved_head)
        hair_kept = 1 if density < 0.5 else 0  # the edited joint is kept besides the decoded ones
        assert out.groups.count("hair") >= SECONDARY_BY_DENSITY[density][0]
        assert out.groups.count("hair") <= SECONDARY_BY_DENSITY[density][0] + hair_kept + 1
    # the counts still move with density
    prediction.set_density(0.0)
    low = len(state.rig.skeleton)
    prediction.set_density(1.0)
    assert len(state.rig.skeleton) > low


def test_no_density_for_a_loaded_rig_or_the_regression_baseline(tmp_path):
    from app.state import RigInfo

    state, doc, prediction, _ = density_studio(rotate=False)
    info = state.rig_info
    state.rig_info = RigInfo(info.steps, info.seed, predictor="regression", samples=info.samples)
    assert prediction.density_source().info.predictor == "gsdiff"  # what made the rig, not the panel's field
    state.save_rig(tmp_path / "c.rig.json")
    doc.load_rig(tmp_path / "c.rig.json")
    revision = state.rig_revision
    prediction.take_result()
    assert prediction.density_source() is None
    prediction.set_density(0.0)
    assert state.rig_revision == revision


def test_resampling_hair_keeps_every_other_joint_bit_identical_as_one_undo_step():
    from dataclasses import replace

    from app.rig_worker import PredictedRig
    from app.rigging import RigDone, RigOutcome
    from drive_core.rig import Rig
    from drive_core.rigging.decoding import decode

    state, doc, prediction, samples = density_studio()
    before, info_before = state.rig, state.rig_info
    prediction.resample_group("hair")
    (request,) = prediction.job.started
    assert request.keep is before.skeleton and request.resample == ("hair",) and request.seed == 1
    # what the rigger returns (studio frame): the kept joints, two new hair joints
    keep_studio = request.keep.transformed(request.orientation)
    kept, _ = keep_studio.subset(np.array([g != "hair" for g in keep_studio.groups]))
    new_hair = replace(samples.clusters, centres=samples.clusters.centres[:1] + 0.01, p=np.ones(1),
                       groups=np.zeros(1, np.int64), chosen=np.ones(1, bool))  # fewer than the cloth joints
    studio = replace(samples.in_frame(request.orientation), clusters=new_hair).with_kept(kept, ("hair",))
    skeleton = decode(studio)
    assert skeleton.groups.count("hair") == 1
    rig = Rig(skeleton, nearest_skin(skeleton, request.gaussians.means))
    prediction.job.done = RigDone(RigOutcome(request, PredictedRig(rig, {}, (), studio), False), None, 0.1)
    prediction.take_result()

    after = state.rig.skeleton
    assert after.groups.count("hair") == 1 and state.rig_info.seed == 1 and not state.editor.skin_stale
    for j, (name, group) in enumerate(zip(before.skeleton.names, before.skeleton.groups)):
        if group != "hair":  # bit for bit, in the file's frame, although the rigger worked turned
            i = after.index(name)
            assert after.positions[i].tobytes() == before.skeleton.positions[j].tobytes(), name
            assert after.groups[i] == group
    assert doc.undo_label() == "Re-sample hair (seed 1)"
    # the density slider now re-decodes the new hair only, the cloth kept as it is
    prediction.set_density(0.0)
    assert secondary_counts(state.rig.skeleton) == (1, 2) and state.rig_info.seed == 1
    prediction.set_density(1.0)
    assert secondary_counts(state.rig.skeleton) == (1, 2)  # no other hair was sampled: the same skeleton
    doc.undo()
    doc.undo()
    assert state.rig.skeleton is before.skeleton
    prediction.take_result()
    assert state.rig_info is info_before  # the samples of the rig shown
    prediction.set_density(1.0)
    assert secondary_counts(state.rig.skeleton) == SECONDARY_BY_DENSITY[1.0]


def test_a_resample_for_a_skeleton_edited_meanwhile_is_discarded():
    from app.rig_worker import PredictedRig

    state, doc, prediction, samples = density_studio(rotate=False)
    prediction.resample_group("cloth")
    (request,) = prediction.job.started
    doc.edit("move", 0, state.rig.skeleton.positions[0] + 0.01)  # the user goes on editing
    edited = state.rig
    assert not doc.accept_resampled(request, PredictedRig(edited, {}, ()))
    assert state.rig is edited and "edited meanwhile" in state.status


def test_resampling_the_selected_chain_keeps_every_other_joint_of_every_group():
    from app.rig_worker import PredictedRig
    from app.rigging import RigDone, RigOutcome
    from drive_core.rig import Rig
    from drive_core.skeleton import Skeleton

    state, doc, prediction, samples = density_studio()
    before = state.rig.skeleton
    hair = [i for i, g in enumerate(before.groups) if g == "hair"]
    prediction.resample_chain(hair[0])
    (request,) = prediction.job.started
    assert request.fill and request.resample == ("hair",) and request.base is before
    assert before.names[hair[0]] not in request.keep.names and len(request.keep) < len(before)
    # what the rigger returns (studio frame): every kept joint, and one new hair joint
    keep_studio = request.keep.transformed(request.orientation)
    names = list(keep_studio.names) + ["J_Sec_Hair_New"]
    parents = [None if p < 0 else keep_studio.names[p] for p in keep_studio.parents] + ["J_Bip_C_Head"]
    positions = np.vstack([keep_studio.positions, keep_studio.positions[keep_studio.index("J_Bip_C_Head")] + 0.02])
    skeleton = Skeleton.from_parent_names(names, parents, positions, list(keep_studio.groups) + ["hair"])
    rig = Rig(skeleton, nearest_skin(skeleton, request.gaussians.means))
    prediction.job.done = RigDone(RigOutcome(request, PredictedRig(rig, {}, (), None), False), None, 0.1)
    prediction.take_result()
    after = state.rig.skeleton
    for j, name in enumerate(request.keep.names):  # every kept joint, hair too, bit for bit in the file's frame
        assert after.positions[after.index(name)].tobytes() == request.keep.positions[j].tobytes(), name
    assert "J_Sec_Hair_New" in after.names and before.names[hair[0]] not in after.names
    assert doc.undo_label() == "Re-sample hair chain (seed 1)"
    doc.undo()
    assert state.rig.skeleton is before

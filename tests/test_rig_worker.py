"""The rigging process (app/rig_worker.py) behind the studio's RigJob, with stand-in riggers
that the child imports from here: the rig comes back exactly, stages are followed, errors are
one line, a failed model load is tried again by a new process; the secondary samples come back
whole, and a request picks its predictor and its kept joints."""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from app.rig_worker import WORKER_NICENESS
from app.rigging import RigJob
from app.state import AppState
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights
from drive_core.skeleton import Skeleton

RUN_TIMEOUT_S = 60.0  # a first run starts a Python process (shared, loaded cores)


def blob(n: int = 40) -> Gaussians:
    rng = np.random.default_rng(1)
    return Gaussians.from_activated(rng.normal(size=(n, 3)), np.full((n, 3), 0.02), np.tile([1.0, 0, 0, 0], (n, 1)),
                                    np.full(n, 0.9), colors=rng.uniform(size=(n, 3)))


def expected_rig(g: Gaussians, seed: int) -> Rig:
    """What SplatChainRigger returns: joints at the first three means (shifted by the seed), each
    splat skinned to joint (index mod 3) with weight 1."""
    skeleton = Skeleton(("root", "spine", "head"), np.array([-1, 0, 1]), g.means[:3] + seed, ("body",) * 3)
    n = len(g)
    index = np.zeros((n, 4), np.int32)
    index[:, 0] = np.arange(n) % 3
    weight = np.zeros((n, 4), np.float32)
    weight[:, 0] = 1.0
    return Rig(skeleton, SkinWeights(g.means, index, weight))


class SplatChainRigger:
    """Reports two stages, then returns `expected_rig`; steps 13 is refused."""

    def __init__(self, predictor: str):
        self.predictor = predictor

    def rig(self, gaussians, steps, seed, progress):
        if steps == 13:
            raise DriveValueError("13 sampling steps are unlucky")
        progress("orientation", 0.125)
        progress("views", 0.25)
        return SimpleNamespace(rig=expected_rig(gaussians, seed), timings={"orientation": 0.5, "views": 0.25},
                               warnings=["looks like a chain"])


class NicenessRigger:
    """Answers with the niceness the rigging process runs at, as its one warning."""

    def __init__(self, predictor: str):
        pass

    def rig(self, gaussians, steps, seed, progress):
        return SimpleNamespace(rig=expected_rig(gaussians, seed), timings={}, warnings=[str(os.nice(0))])


def broken_models(predictor: str):
    raise DriveValueError("models/body.pt: missing model file")


def stand_in_samples(kept: Skeleton | None = None):
    """Secondary samples with every field distinct (so a mixed-up field shows)."""
    from drive_core.rigging.consensus import Clusters
    from drive_core.rigging.decoding import SecondarySamples

    rng = np.random.default_rng(7)
    clusters = Clusters(rng.normal(size=(5, 3)), np.array([1.0, 0.75, 0.5, 0.25, 0.125]),
                        np.array([0, 1, 0, 2, 1]), np.array([True, True, True, False, False]))
    to_output = np.eye(4)
    to_output[:3, 3] = (0.5, 0.25, 0.125)
    return SecondarySamples(rng.normal(size=(3, 6, 4)).astype(np.float32), rng.integers(0, 3, (3, 6)), clusters,
                            rng.normal(size=(25, 3)).astype(np.float32), rng.normal(size=(9, 3)).astype(np.float32),
                            rng.normal(size=(9, 3)).astype(np.float32), to_output, kept,
                            rng.normal(size=(11, 3)).astype(np.float32), rng.integers(0, 4, 11), rng.random(11) < 0.5)


class KeepingRigger:
    """One per predictor: the rig is the kept joints as given (or `expected_rig`), the warnings
    name the predictor and what was re-sampled, the samples are `stand_in_samples(keep)`; the
    regression predictor fails to load."""

    def __init__(self, predictor: str):
        if predictor == "regression":
            raise DriveValueError("baselines/regression.pt: missing model file")
        self.predictor = predictor

    def rig(self, gaussians, steps, seed, progress, keep=None, resample=(), fill=False):
        rig = expected_rig(gaussians, seed)
        if keep is not None:
            rig = Rig(keep, SkinWeights(gaussians.means, rig.skin.joint_index, rig.skin.joint_weight))
        return SimpleNamespace(rig=rig, timings={}, warnings=[self.predictor, ",".join(resample)],
                               samples=stand_in_samples(keep))


def finish(job: RigJob):
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while time.monotonic() < deadline:
        done = job.poll()
        if done is not None:
            return done
        time.sleep(0.01)
    raise AssertionError("the rigging process did not answer")


def test_the_rig_comes_back_exactly_with_its_stages_timings_and_warnings():
    state = AppState()
    g = blob()
    state.open_document(Path("chain.ply"), g)
    woken = []
    job = RigJob(load=SplatChainRigger, wake=lambda: woken.append(1))
    try:
        request = state.rig_request(0, 2)
        assert job.start(request) and job.busy and job.progress[0] == "loading models"
        done = finish(job)
        assert done.error is None and not done.outcome.cancelled and not job.busy
        predicted, want = done.outcome.result, expected_rig(request.gaussians, 2)
        assert predicted.rig.skeleton.names == want.skeleton.names
        np.testing.assert_array_equal(predicted.rig.skeleton.positions, want.skeleton.positions)
        np.testing.assert_array_equal(predicted.rig.skeleton.parents, want.skeleton.parents)
        np.testing.assert_array_equal(predicted.rig.skin.joint_index, want.skin.joint_index)
        np.testing.assert_array_equal(predicted.rig.skin.points, g.means)
        assert predicted.timings == {"orientation": 0.5, "views": 0.25}
        assert predicted.warnings == ("looks like a chain",)
        assert done.outcome.load_seconds > 0 and woken  # the first run waited for the process; the UI was woken
        assert job.progress == ("sampling", 0.25)  # the stage after the last one reported

        # the same process rigs the next request; its error comes back as one line
        assert job.start(state.rig_request(13, 0))
        failed = finish(job)
        assert failed.outcome is None and failed.error == "13 sampling steps are unlucky"
        assert job.start(state.rig_request(0, 5))
        again = finish(job)
        assert again.error is None and again.outcome.load_seconds == 0.0
        np.testing.assert_array_equal(again.outcome.result.rig.skeleton.positions, g.means[:3] + 5)
    finally:
        job.shutdown()


def test_the_rigging_process_yields_the_cores_to_the_ui():
    """The child runs nicer than the studio, so a UI frame gets a core while the model works."""
    state = AppState()
    state.open_document(Path("chain.ply"), blob())
    job = RigJob(load=NicenessRigger)
    try:
        assert job.start(state.rig_request(0, 0))
        done = finish(job)
        assert done.error is None
        assert int(done.outcome.result.warnings[0]) == min(19, os.nice(0) + WORKER_NICENESS)
    finally:
        job.shutdown()


def test_a_failed_model_load_is_one_line_and_the_next_run_tries_again():
    state = AppState()
    state.open_document(Path("chain.ply"), blob())
    job = RigJob(load=broken_models)
    try:
        for _ in range(2):
            assert job.start(state.rig_request(0, 0))
            done = finish(job)
            assert done.outcome is None and done.error == "models/body.pt: missing model file"
            assert not job.busy
    finally:
        job.shutdown()


def test_samples_come_back_whole_and_a_request_picks_its_predictor_and_kept_joints():
    from app.rig_worker import PREDICTORS

    state = AppState()
    g = blob()
    state.open_document(Path("chain.ply"), g)
    state.rotate("X", 90)
    keep = Skeleton(("root", "spine", "hair"), np.array([-1, 0, 1]), g.means[:3], ("body", "body", "hair"))  # file
    job = RigJob(load=KeepingRigger)
    try:
        assert job.start(state.rig_request(0, 3, PREDICTORS[0], keep, ("cloth",)))
        done = finish(job)
        assert done.error is None
        result = done.outcome.result
        assert result.warnings == ("gsdiff", "cloth")
        # the kept joints reached the rigger in the frame of the Gaussians it rigged
        turned = keep.transformed(state.document.orientation)
        np.testing.assert_allclose(result.rig.skeleton.positions, turned.positions, atol=1e-6)
        want, got = stand_in_samples(result.rig.skeleton), result.samples
        for field in ("slots", "slot_groups", "body", "points", "flow", "to_output"):
            np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
            assert getattr(got, field).dtype == getattr(want, field).dtype, field
        for field in ("centres", "p", "groups", "chosen"):
            np.testing.assert_array_equal(getattr(got.clusters, field), getattr(want.clusters, field))
        assert got.kept.names == keep.names and got.kept.groups == keep.groups
        np.testing.assert_array_equal(got.kept.positions, result.rig.skeleton.positions)

        # another predictor is loaded in the same process when first asked for; its failure is one line
        assert job.start(state.rig_request(0, 0, "regression"))
        failed = finish(job)
        assert failed.error == "baselines/regression.pt: missing model file"
        assert job.start(state.rig_request(0, 4))  # the default predictor still there
        again = finish(job)
        assert again.error is None and again.outcome.load_seconds == 0.0 and again.outcome.result.samples.kept is None
    finally:
        job.shutdown()


def test_the_shape_predictor_rigs_along_the_shape_without_models_and_refuses_resampling():
    """The studio's "shape" predictor: `load_rigger` gives a ShapeRigger (no models), which the
    rigging process serves like a Rigger: on a bent tube every joint lies on the tube's axis and
    every splat is skinned; re-sampling a group is refused with one line."""
    import io

    from app.rig_worker import (PREDICTORS, ShapeRigger, arrays_skeleton, gaussians_arrays, load_rigger,
                                read_message, rig_options, serve, write_message)
    from drive_core.skeleton import Skeleton as Sk

    assert "shape" in PREDICTORS and isinstance(load_rigger("shape"), ShapeRigger)
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 2.0, 3000)  # an L: 1 along +X, then 1 up +Y, radius 0.05
    axis = np.where(t[:, None] < 1.0, np.stack([t, 0 * t, 0 * t], 1), np.stack([1 + 0 * t, t - 1.0, 0 * t], 1))
    points = axis + rng.normal(0.0, 0.02, (len(t), 3))
    n = len(points)
    g = Gaussians.from_activated(points, np.full((n, 3), 0.01), np.tile([1.0, 0, 0, 0], (n, 1)), np.full(n, 0.9),
                                 colors=np.full((n, 3), 0.5))
    keep = Sk(("root",), np.array([-1]), points[:1], ("body",))
    requests, replies = io.BytesIO(), io.BytesIO()
    write_message(requests, ("rig", gaussians_arrays(g), rig_options(0, 0, "shape", None, ())))
    write_message(requests, ("rig", gaussians_arrays(g), rig_options(0, 1, "shape", keep, ("hair",))))
    requests.seek(0)
    assert serve(lambda predictor: ShapeRigger(), requests, replies) == 0
    replies.seek(0)
    messages = []
    while True:
        try:
            messages.append(read_message(replies))
        except EOFError:
            break
    assert [m[0] for m in messages] == ["ready", "progress", "rigged", "failed"]
    rig = messages[2][1]
    joints = arrays_skeleton(rig).positions
    corner = np.array([1.0, 0.0, 0.0])  # distance to the L: to the nearest point of either segment
    along_x = np.stack([np.clip(joints[:, 0], 0.0, 1.0), 0 * joints[:, 0], 0 * joints[:, 0]], 1)
    along_y = corner + np.stack([0 * joints[:, 1], np.clip(joints[:, 1], 0.0, 1.0), 0 * joints[:, 1]], 1)
    off_axis = np.minimum(np.linalg.norm(joints - along_x, axis=1), np.linalg.norm(joints - along_y, axis=1))
    assert len(joints) >= 6 and off_axis.max() < 0.1
    assert rig["joint_index"].shape == (n, 4) and np.allclose(rig["joint_weight"].sum(axis=1), 1.0, atol=1e-5)
    assert "\n" not in messages[3][1] and "no samples to re-sample" in messages[3][1]

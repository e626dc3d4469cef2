"""app.exporting: video / GIF / PNG frames on the export worker (own GL context), cancel, rig/GLB/BVH."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.exporting import ExportJob, VideoSettings, character_as_shown, export_bvh, export_glb, export_rig
from app.state import rotation_4x4
from drive_core.data.synthetic import generate_character
from drive_core.errors import DriveValueError
from drive_core.rig import Rig, read_rig
from drive_core.resources import asset_path

pytestmark = pytest.mark.gl
WALK = asset_path("motions", "walk.bvh")


@pytest.fixture(scope="module")
def character():
    c = generate_character(0, n_splats=1500)
    return character_as_shown(c.gaussians, Rig(c.skeleton, c.skin), np.eye(4))


def wait(job: ExportJob, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while (done := job.poll()) is None:
        assert time.monotonic() < deadline, "export timed out"
        time.sleep(0.02)
    return done


def test_settings_are_checked(tmp_path):
    with pytest.raises(DriveValueError):
        VideoSettings(tmp_path / "a.mp4", "avi", WALK)
    with pytest.raises(DriveValueError):
        VideoSettings(tmp_path / "a.mp4", "mp4", WALK, camera="crane")
    with pytest.raises(DriveValueError):
        VideoSettings(tmp_path / "a.mp4", "mp4", WALK, transparent=True)


def test_mp4_gif_and_transparent_png_frames_on_the_worker(character, tmp_path):
    from PIL import Image

    from drive_core.io.video import read_video_frames

    job = ExportJob()
    try:
        mp4 = tmp_path / "walk.mp4"
        assert job.start_video(character, VideoSettings(mp4, "mp4", WALK, size=(96, 96), fps=12, seconds=1.0))
        done = wait(job)
        assert done.error is None and not done.cancelled and "12 frames" in done.summary
        frames = read_video_frames(mp4)
        assert len(frames) == 12 and frames[0].shape == (96, 96, 3) and frames[0].max() > 50

        gif = tmp_path / "walk.gif"
        job.start_video(character, VideoSettings(gif, "gif", WALK, size=(64, 64), fps=8, seconds=0.5, camera="orbit"))
        assert wait(job).error is None
        assert Image.open(gif).n_frames == 4

        pngs = tmp_path / "frames"
        job.start_video(character, VideoSettings(pngs, "png", WALK, size=(64, 64), fps=4, seconds=0.5,
                                                 transparent=True))
        assert wait(job).error is None
        first = np.asarray(Image.open(pngs / "frame_0000.png"))
        assert first.shape == (64, 64, 4) and first[0, 0, 3] == 0 and first[..., 3].max() > 200
    finally:
        job.shutdown()


def test_cancel_stops_between_frames_and_leaves_no_file(character, tmp_path):
    job = ExportJob()
    try:
        out = tmp_path / "long.mp4"
        job.start_video(character, VideoSettings(out, "mp4", WALK, size=(64, 64), fps=30))
        job.cancel()
        done = wait(job)
        assert done.cancelled and done.error is None and not out.exists()
    finally:
        job.shutdown()


def test_rig_glb_and_bvh_from_the_shown_character(tmp_path):
    from drive_core.io.bvh import read_bvh

    c = generate_character(1, n_splats=800)
    turn = rotation_4x4("Y", 90)
    shown = character_as_shown(c.gaussians.transformed(turn), Rig(c.skeleton, c.skin), turn)
    np.testing.assert_allclose(shown.skeleton.positions, c.skeleton.transformed(turn).positions, atol=1e-6)
    path = export_rig(Rig(c.skeleton, c.skin), tmp_path / "char")
    assert path.name == "char.rig.json" and len(read_rig(path).skeleton) == len(c.skeleton)
    info = export_glb(shown, tmp_path / "char.glb", WALK)
    assert info["joints"] == len(c.skeleton) and info["frames"] > 10 and (tmp_path / "char.glb").stat().st_size > 1000
    frames = export_bvh(shown, tmp_path / "walk.bvh", WALK)
    assert frames > 10 and read_bvh(tmp_path / "walk.bvh").frame_count == frames

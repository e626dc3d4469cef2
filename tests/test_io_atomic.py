import os
import signal
import time

import numpy as np
import pytest

from drive_core.errors import DriveError
from drive_core.atomic import _signals_held, write_atomic
from drive_core.io.image import save_image
from drive_core.io.video import write_video


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "data.bin"
    target.write_bytes(b"old")

    def payloads():
        yield b"new-partial"
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        write_atomic(target, payloads())
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["data.bin"]


def test_unwritable_destination_is_a_drive_error_naming_the_file(tmp_path):
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    with pytest.raises(DriveError, match="not_a_dir"):
        save_image(blocker / "out.png", np.zeros((4, 4, 3), np.uint8))


def test_interrupted_video_leaves_no_file(tmp_path):
    def frames():
        yield np.zeros((16, 16, 3), np.uint8)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_video(tmp_path / "clip.mp4", frames())
    assert list(tmp_path.iterdir()) == []


def test_an_encoder_that_fails_midway_is_a_drive_error_and_leaves_no_file(tmp_path, monkeypatch):
    """Frames go to ffmpeg from a thread: a write failing there (ffmpeg gone) comes back to the
    caller as one error naming the file, the rest of the frames are not waited for, and the
    temporary file is removed."""
    import imageio_ffmpeg

    taken = []

    def failing_writer(path, size, **options):
        open(path, "wb").close()  # ffmpeg has created its output
        while True:  # imageio-ffmpeg's writer: primed with send(None), then a frame per send
            frame = yield
            taken.append(frame.shape)
            if len(taken) == 2:
                raise OSError("[Errno 32] Broken pipe")

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", failing_writer)
    with pytest.raises(DriveError, match=r"clip\.mp4: video encoding failed: .*Broken pipe"):
        write_video(tmp_path / "clip.mp4", (np.zeros((16, 16, 3), np.uint8) for _ in range(50)))
    assert 2 <= len(taken) < 50
    assert list(tmp_path.iterdir()) == []


def test_video_frames_are_copied_before_they_are_queued(tmp_path, monkeypatch):
    """The caller may reuse its frame array: each queued frame is its own copy."""
    import imageio_ffmpeg

    seen = []

    def recording_writer(path, size, **options):
        open(path, "wb").close()
        while True:
            frame = yield
            seen.append(frame.copy())

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", recording_writer)
    buffer = np.zeros((8, 8, 3), np.uint8)

    def frames():
        for value in range(5):
            buffer[:] = value
            yield buffer

    assert write_video(tmp_path / "clip.mp4", frames()) == 5
    assert [int(f[0, 0, 0]) for f in seen] == [0, 1, 2, 3, 4]


def test_a_signal_during_a_hold_arrives_on_leaving_it():
    # Ctrl-C's usual handler, also where the tests run in a background job (SIGINT ignored there)
    original = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        reached_end_of_hold = False
        with pytest.raises(KeyboardInterrupt):
            with _signals_held():
                with _signals_held():  # nested: the inner hold passes it to the outer one
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.05)  # the handler runs at the next bytecode; it must only record
                time.sleep(0.05)
                reached_end_of_hold = True
        assert reached_end_of_hold
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, original)

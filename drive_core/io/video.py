"""Write frames to H.264 MP4 through the ffmpeg binary that imageio-ffmpeg ships; writes are atomic.

Frames go to ffmpeg from a thread of their own (`_Encoder`): writing a 1280 x 720 frame into the
pipe waits for ffmpeg to take it, and the caller renders the next frame meanwhile (the pipe write
releases the GIL)."""

from __future__ import annotations

import os
import queue
import threading
from pathlib import Path
from typing import Iterable

import numpy as np

from drive_core.errors import DriveError
from drive_core.atomic import atomic_output


#: x264's speed preset: at the default quality (CRF 10) "veryfast" encodes a 1280 x 720 frame in
#: 7.8 ms against 12.7 ms for x264's own default ("medium"), on a core the renderer also needs.
X264_PRESET = "veryfast"
#: Frames waiting for the encoder thread at most; the caller waits when it is this far ahead.
FRAMES_IN_FLIGHT = 2


class _Encoder:
    """An ffmpeg H.264 writer of (H, W, 3) uint8 frames to `path` fed from a thread: `put` queues
    a frame, `finish` waits until every frame went out. A failure to encode is raised by the next
    `put` or by `finish` as a DriveError naming `shown` (the file the user asked for)."""

    def __init__(self, path: Path, shown: Path, size: tuple[int, int], fps: float, quality: int):
        import imageio_ffmpeg

        self._shown = shown
        self._writer = imageio_ffmpeg.write_frames(
            str(path), size, fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=quality,
            macro_block_size=1, ffmpeg_log_level="error", output_params=["-preset", X264_PRESET])
        try:
            self._writer.send(None)  # starts ffmpeg
        except (RuntimeError, OSError) as exc:
            raise DriveError(f"{shown}: video encoding failed: {exc}") from None
        self._frames: queue.Queue = queue.Queue(maxsize=FRAMES_IN_FLIGHT)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._pump, name="video-encoder", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while (frame := self._frames.get()) is not None:
            if self._error is None:  # after a failure, frames are taken and dropped until the end
                try:
                    self._writer.send(frame)
                except BaseException as exc:  # raised again on the caller's thread
                    self._error = exc

    def _raise_failure(self) -> None:
        if self._error is not None:
            raise DriveError(f"{self._shown}: video encoding failed: {self._error}") from None

    def put(self, frame: np.ndarray) -> None:
        self._raise_failure()
        self._frames.put(frame)

    def finish(self) -> None:
        """Wait for the queued frames to be written."""
        self._frames.put(None)
        self._thread.join()
        self._raise_failure()

    def close(self) -> None:
        """End the thread (if `finish` was not reached) and the ffmpeg process."""
        if self._thread.is_alive():  # stopped before `finish`: the few frames queued go out first
            self._frames.put(None)
            self._thread.join()
        self._writer.close()


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 24.0, quality: int = 8) -> int:
    """Encode (H, W, 3) uint8 frames to `path` (.mp4, H.264, yuv420p). Returns the frame count.

    The file appears only when encoding succeeded (temp file + rename). Odd sizes are padded
    to even ones, as yuv420p requires. Each frame is copied before it is queued, so the caller
    may reuse its array."""
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise DriveError(f"{path}: only .mp4 video output is supported")
    count = 0
    with atomic_output(path, suffix=".mp4") as tmp:
        encoder = None
        try:
            for frame in frames:
                frame = np.asarray(frame)[..., :3]
                h, w = frame.shape[:2]
                frame = np.pad(frame.astype(np.uint8, copy=False), ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
                if encoder is None:
                    encoder = _Encoder(tmp, path, (frame.shape[1], frame.shape[0]), fps, quality)
                encoder.put(frame)
                count += 1
            if encoder is None:
                raise DriveError(f"{path}: no frames to write")
            encoder.finish()
        finally:
            if encoder is not None:
                encoder.close()
    return count


def read_video_frames(path: str | os.PathLike) -> list[np.ndarray]:
    """Decode a video back to (H, W, 3) uint8 frames (tests and checks)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3) for buf in reader]

"""Write frames to H.264 MP4 through the ffmpeg binary that imageio-ffmpeg ships; writes are atomic."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

import numpy as np

from drive_core.errors import DriveError
from drive_core.atomic import atomic_output


#: x264's speed preset: at the default quality (CRF 10) "veryfast" encodes a 1280 x 720 frame in
#: 7.8 ms against 12.7 ms for x264's own default ("medium"), on a core the renderer also needs.
X264_PRESET = "veryfast"


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 24.0, quality: int = 8) -> int:
    """Encode (H, W, 3) uint8 frames to `path` (.mp4, H.264, yuv420p). Returns the frame count.

    The file appears only when encoding succeeded (temp file + rename). Odd sizes are padded
    to even ones, as yuv420p requires."""
    import imageio_ffmpeg

    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise DriveError(f"{path}: only .mp4 video output is supported")
    count = 0
    with atomic_output(path, suffix=".mp4") as tmp:
        writer = None
        try:
            for frame in frames:
                frame = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
                h, w = frame.shape[:2]
                frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
                if writer is None:
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp), (frame.shape[1], frame.shape[0]), fps=fps, codec="libx264",
                        pix_fmt_out="yuv420p", quality=quality, macro_block_size=1, ffmpeg_log_level="error",
                        output_params=["-preset", X264_PRESET],
                    )
                    writer.send(None)
                writer.send(frame)
                count += 1
            if writer is None:
                raise DriveError(f"{path}: no frames to write")
        except (RuntimeError, BrokenPipeError) as exc:
            raise DriveError(f"{path}: video encoding failed: {exc}") from None
        finally:
            if writer is not None:
                writer.close()
    return count


def read_video_frames(path: str | os.PathLike) -> list[np.ndarray]:
    """Decode a video back to (H, W, 3) uint8 frames (tests and checks)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return [np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3) for buf in reader]

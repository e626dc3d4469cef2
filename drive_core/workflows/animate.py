"""Rendering a rigged character playing a clip: camera paths, frames through the GPU LBS hook, and
the MP4 or PNG sequence they go to (`drive animate`).

The skin is bound once (`SplatRenderer.set_skin`); each frame uploads that frame's skinning
matrices (`pose.skinning_matrices`) and renders offscreen. Cameras are framed on the rest pose's
bounds: `front` and `orbit` on those bounds swept along the hips' path over the clip (so a walk
stays in view), `follow` on the rest bounds moved with the hips' horizontal position per frame
(vertical bob is not followed, so the ground does not jitter). `orbit` turns ORBIT_DEG_PER_S.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from drive_core.workflows.character import Character, clip_for_rig, load_character
from drive_core.motion import Motion
from drive_core.pose import skinning_matrices
from drive_core.errors import DriveValueError
from drive_core.render.camera import Camera
from drive_core.render.views import framed_camera
from drive_core.io.image import save_image
from drive_core.io.video import write_video
from drive_core.progress import Progress
from drive_core.render.offscreen import OffscreenTarget, shared_headless_context
from drive_core.render.splat_renderer import SplatRenderer

CAMERA_MODES = ("orbit", "front", "follow")
#: Frames are drawn into an RGBA8 target, not the RGBA16F one still images use: the video is 8-bit,
#: the blending rounds to 1/255 at each layer instead of at the end (on a 40k-splat character at
#: 1280x720: mean difference 0.06 of a level, 0.2% of values more than 2 levels off, at most 8),
#: and on llvmpipe a frame takes about a fifth less (the blend and the read-back are cheaper).
VIDEO_TARGET_FLOAT = False
#: How fast the orbit camera turns about the character, degrees per second.
ORBIT_DEG_PER_S = 30.0
_HIPS = "J_Bip_C_Hips"


def hips_path(motion: Motion) -> np.ndarray:
    """(F, 3) float64 world position of the hips (else the root) in each frame."""
    j = motion.joint_names.index(_HIPS) if _HIPS in motion.joint_names else 0
    return motion.global_positions()[:, j].astype(np.float64)


def camera_path(rest_min: np.ndarray, rest_max: np.ndarray, path: np.ndarray, mode: str, fps: float,
                width: int, height: int) -> list[Camera]:
    """One camera per frame. rest_min, rest_max: (3,) the rest pose's bounds; path: (F, 3) the hips'
    positions, path[0] taken as where the rest bounds are; mode: one of CAMERA_MODES."""
    if mode not in CAMERA_MODES:
        raise DriveValueError(f"unknown camera {mode!r}: use one of {', '.join(CAMERA_MODES)}")
    lo, hi = np.asarray(rest_min, dtype=np.float64), np.asarray(rest_max, dtype=np.float64)
    shift = np.asarray(path, dtype=np.float64) - path[0]
    if mode == "follow":
        shift[:, 1] = 0.0
        return [framed_camera(lo + s, hi + s, 0.0, width, height) for s in shift]
    swept_lo, swept_hi = lo + np.minimum(shift.min(axis=0), 0.0), hi + np.maximum(shift.max(axis=0), 0.0)
    turn = ORBIT_DEG_PER_S / fps if mode == "orbit" else 0.0
    return [framed_camera(swept_lo, swept_hi, turn * f, width, height) for f in range(len(shift))]


def animation_frames(character: Character, motion: Motion, camera: str = "front", size: tuple[int, int] = (640, 640),
                     background=(0.0, 0.0, 0.0), sort: str = "gpu", progress: bool = True) -> Iterator[np.ndarray]:
    """Render every frame of `motion` (a Motion over the character's joints) as (H, W, 3) uint8,
    lazily; GL resources are released when the generator finishes or is closed."""

    width, height = size
    bones = skinning_matrices(motion, character.skeleton)
    lo, hi = character.gaussians.robust_bounds(trim=0.01)
    cameras = camera_path(lo, hi, hips_path(motion), camera, motion.fps, width, height)
    ctx = shared_headless_context()
    renderer = SplatRenderer(ctx, sort=sort)
    target = OffscreenTarget(ctx, width, height, float_color=VIDEO_TARGET_FLOAT)
    try:
        renderer.set_gaussians(character.gaussians)
        renderer.set_skin(character.skin.joint_index, character.skin.joint_weight)
        with Progress(len(cameras), "Rendering animation", enabled=progress) as bar:
            for matrices, cam in zip(bones, cameras):
                renderer.set_bone_matrices(matrices)
                target.begin(tuple(background) + (1.0,))
                renderer.render(cam)
                yield target.read_rgb8()
                bar.advance()
    finally:
        target.release()
        renderer.release()


def write_png_sequence(directory: str | os.PathLike, frames: Iterable[np.ndarray]) -> int:
    """Write frames as DIR/frame_0000.png, ... (each file atomic). Returns the count."""

    directory = Path(directory)
    count = 0
    for count, frame in enumerate(frames, start=1):
        save_image(directory / f"frame_{count - 1:04d}.png", frame)
    return count


def animate_file(input_path: str | os.PathLike, rig_path: str | os.PathLike | None, motion_path: str | os.PathLike,
                 output: str | os.PathLike | None = None, frames_dir: str | os.PathLike | None = None,
                 camera: str = "front", size: tuple[int, int] = (640, 640), fps: float = 24.0,
                 in_place: bool = False, up: str = "+Y", background=(0.0, 0.0, 0.0), sort: str = "gpu",
                 progress: bool = True) -> int:
    """`drive animate`: render `input_path` rigged by `rig_path` playing the BVH `motion_path`,
    retargeted and resampled to `fps`, to an H.264 MP4 `output` or, with `frames_dir`, a PNG
    sequence. Returns the frame count."""

    if (output is None) == (frames_dir is None):
        raise DriveValueError("give exactly one of -o OUT.mp4 and --frames DIR")
    if camera not in CAMERA_MODES:
        raise DriveValueError(f"unknown camera {camera!r}: use one of {', '.join(CAMERA_MODES)}")
    character = load_character(input_path, rig_path, up)
    motion = clip_for_rig(character.skeleton, motion_path, fps=fps, in_place=in_place, points=character.skin.points,
                          springs=character.springs)
    frames = animation_frames(character, motion, camera, size, background, sort, progress)
    if frames_dir is not None:
        return write_png_sequence(frames_dir, frames)
    return write_video(output, frames, fps=fps)

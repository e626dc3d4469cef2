"""Exports from the studio, with no imgui: a video (MP4, GIF) or PNG frames of the character playing
a clip, and the rig (.rig.json), a rigged GLB and a retargeted BVH, all from the rig as edited.

The work is the library's: `clip_for_rig` retargets the clip (spring bones included),
`skinning_matrices` poses it, `camera_path` frames it (drive_core.workflows.animate.CAMERA_MODES),
`SplatRenderer` renders it, `write_video`, `write_rigged_glb`, `write_bvh`, `write_rig` write it.
The frame loop is ours rather than `animation_frames` because it keeps the alpha channel for
transparent PNG frames and stops between frames when cancelled. It renders on the export worker
with that thread's own headless context (`shared_headless_context` is per thread: a GL context is
current only on the thread that made it).

`ExportJob` runs one export at a time on a worker thread with progress and cancel.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from drive_core.workflows.animate import CAMERA_MODES, camera_path, hips_path
from drive_core.workflows.character import Character, clip_for_rig, turned_springs
from drive_core.errors import DriveError, DriveValueError
from drive_core.rig import Rig, SkinWeights, write_rig

from app.worker import BackgroundTask

VIDEO_FORMATS = ("mp4", "gif", "png")  # png: a folder of frame_0000.png ...
FORMAT_LABELS = {"mp4": "MP4 video (H.264)", "gif": "GIF (loops)", "png": "PNG frames"}


class ExportCancelled(DriveError):
    """The user cancelled an export (nothing, or only the frames written so far, remains)."""


@dataclass(frozen=True)
class VideoSettings:
    """One video export. output: the .mp4 / .gif file, or the folder for PNG frames. size: (W, H)
    pixels. camera: one of CAMERA_MODES. background: (r, g, b) in 0..1; transparent: PNG frames
    with alpha instead. seconds: export only the clip's first `seconds` (None: all of it)."""

    output: Path
    format: str
    clip: Path
    size: tuple[int, int] = (640, 640)
    fps: float = 24.0
    camera: str = "front"
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    transparent: bool = False
    seconds: float | None = None

    def __post_init__(self):
        if self.format not in VIDEO_FORMATS:
            raise DriveValueError(f"unknown video format {self.format!r}: use one of {', '.join(VIDEO_FORMATS)}")
        if self.camera not in CAMERA_MODES:
            raise DriveValueError(f"unknown camera {self.camera!r}: use one of {', '.join(CAMERA_MODES)}")
        if min(self.size) < 16 or self.fps <= 0:
            raise DriveValueError(f"bad video size {self.size} or fps {self.fps}")
        if self.transparent and self.format != "png":
            raise DriveValueError("a transparent background needs PNG frames")


def character_as_shown(gaussians, rig: Rig, orientation: np.ndarray) -> Character:
    """The character as the studio shows it (+Y up, facing +Z): `gaussians` are the shown splats
    (the document's file splats turned by `orientation`), `rig` skins the file's splats in the
    file's frame and is turned the same way. Raises DriveValueError for a rig without skin."""
    if rig.skin is None or len(rig.skin) != len(gaussians):
        raise DriveValueError("the rig has no skin for these splats: predict or load a rig first")
    skin = SkinWeights(gaussians.means, rig.skin.joint_index, rig.skin.joint_weight)
    return Character(gaussians, rig.skeleton.transformed(orientation), skin, turned_springs(rig.springs, orientation))


def render_frames(ctx, character: Character, matrices: np.ndarray, cameras, background_rgba) -> Iterator[np.ndarray]:
    """(H, W, 3) uint8 frames, or (H, W, 4) straight-alpha ones when background_rgba's alpha is 0,
    of `character` posed by `matrices` (F, J, 4, 4) from `cameras` (F); GL resources released at the end."""
    from drive_core.render.offscreen import OffscreenTarget, to_uint8
    from drive_core.render.splat_renderer import SplatRenderer

    width, height = cameras[0].width, cameras[0].height
    renderer = SplatRenderer(ctx)
    target = OffscreenTarget(ctx, width, height)
    keep_alpha = background_rgba[3] == 0.0
    try:
        renderer.set_gaussians(character.gaussians)
        renderer.set_skin(character.skin.joint_index, character.skin.joint_weight)
        for m, cam in zip(matrices, cameras):
            renderer.set_bone_matrices(m)
            target.begin(background_rgba)
            renderer.render(cam)
            yield to_uint8(target.read(), keep_alpha=True) if keep_alpha else target.read_rgb8()
    finally:
        target.release()
        renderer.release()


def write_gif(path: Path, frames, fps: float) -> int:
    """Frames (H, W, 3) uint8 as a looping GIF (Pillow, adaptive palette), atomically; the count."""
    from PIL import Image

    from drive_core.atomic import atomic_output

    images = [Image.fromarray(f) for f in frames]
    if not images:
        raise DriveError(f"{path}: no frames to write")
    with atomic_output(path, suffix=".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=max(1, round(1000.0 / fps)), loop=0)
    return len(images)


def export_video(ctx, character: Character, settings: VideoSettings,
                 progress: Callable[[float], bool] = lambda f: True) -> int:
    """Render `character` (+Y up) playing settings.clip and write it. `progress(fraction)` is called
    after every frame; False cancels (raises ExportCancelled). Returns the frame count."""
    from drive_core.workflows.animate import write_png_sequence
    from drive_core.pose import skinning_matrices
    from drive_core.io.video import write_video

    motion = clip_for_rig(character.skeleton, settings.clip, fps=settings.fps, points=character.skin.points,
                          springs=character.springs)
    if settings.seconds is not None:
        motion = motion.subclip(0, max(1, min(motion.frame_count, round(settings.seconds * settings.fps))))
    matrices = skinning_matrices(motion, character.skeleton)
    lo, hi = character.gaussians.robust_bounds(trim=0.01)
    cameras = camera_path(lo, hi, hips_path(motion), settings.camera, motion.fps, *settings.size)
    alpha = 0.0 if settings.transparent else 1.0
    frames = render_frames(ctx, character, matrices, cameras, (*settings.background, alpha))

    def watched():
        for i, frame in enumerate(frames, start=1):
            yield frame
            if not progress(i / len(cameras)):
                raise ExportCancelled(f"{settings.output}: export cancelled")

    if settings.format == "mp4":
        return write_video(settings.output, watched(), fps=settings.fps)
    if settings.format == "gif":
        return write_gif(settings.output, watched(), settings.fps)
    return write_png_sequence(settings.output, watched())


# ---------------------------------------------------------------------- rig, GLB, BVH
def export_rig(rig: Rig, path: Path) -> Path:
    """NAME.rig.json (+ .rig.npz), in the input file's frame (docs/rig_format.md)."""
    path = Path(path)
    if not path.name.endswith(".rig.json"):
        path = path.with_name(path.name.removesuffix(".json").removesuffix(".rig") + ".rig.json")
    write_rig(path, rig)
    return path


def export_glb(character: Character, path: Path, clip: Path | None = None) -> dict:
    """A rigged GLB of the splats (KHR_gaussian_splatting), with the clip retargeted when given."""
    from drive_core.io.gltf_export import write_rigged_glb

    motion = (clip_for_rig(character.skeleton, clip, points=character.skin.points, springs=character.springs)
              if clip is not None else None)
    write_rigged_glb(path, character.skeleton, character.skin, gaussians=character.gaussians, motion=motion)
    return {"joints": len(character.skeleton), "frames": motion.frame_count if motion is not None else 0}


def export_bvh(character: Character, path: Path, clip: Path, fps: float | None = None) -> int:
    """The clip retargeted onto the rig's skeleton (+Y up), as BVH; the frame count."""
    from drive_core.io.bvh import write_bvh

    motion = clip_for_rig(character.skeleton, clip, fps=fps, points=character.skin.points, springs=character.springs)
    write_bvh(path, motion)
    return motion.frame_count


# ---------------------------------------------------------------------- worker
@dataclass(frozen=True)
class ExportDone:
    """A finished export: `summary` (one line for the status bar) unless cancelled or failed."""

    label: str
    summary: str | None
    cancelled: bool
    error: str | None
    seconds: float


class ExportJob:
    """One export at a time on a worker thread (with its own headless GL context, made on first
    use). progress: the fraction done of the export in flight."""

    def __init__(self):
        self._task = BackgroundTask("drive-export")
        self._cancel = threading.Event()
        self.progress = 0.0

    @property
    def busy(self) -> bool:
        return self._task.busy

    @property
    def label(self) -> str:
        return self._task.label

    @property
    def cancelling(self) -> bool:
        return self.busy and self._cancel.is_set()

    def start_video(self, character: Character, settings: VideoSettings) -> bool:
        def run() -> str:
            from drive_core.render.offscreen import shared_headless_context

            count = export_video(shared_headless_context(), character, settings, self._on_progress)
            return f"Exported {count} frames to {settings.output}"

        return self._start(str(settings.output), run)

    def start(self, label: str, fn: Callable[[], str]) -> bool:
        """Run `fn() -> summary` (a rig, GLB or BVH export); False while another export runs."""
        return self._start(label, fn)

    def cancel(self) -> None:
        if self.busy:
            self._cancel.set()

    def poll(self) -> ExportDone | None:
        done = self._task.poll()
        if done is None:
            return None
        cancelled = done.value is _CANCELLED
        return ExportDone(done.label, None if cancelled else done.value, cancelled, done.error, done.seconds)

    def shutdown(self) -> None:
        self._cancel.set()
        self._task.shutdown()

    # ------------------------------------------------------------------ worker thread
    def _start(self, label: str, fn: Callable[[], Any]) -> bool:
        if self.busy:
            return False
        self._cancel.clear()
        self.progress = 0.0

        def run():
            try:
                return fn()
            except ExportCancelled:
                return _CANCELLED

        return self._task.start(label, run)

    def _on_progress(self, fraction: float) -> bool:
        self.progress = fraction
        return not self._cancel.is_set()


_CANCELLED = object()

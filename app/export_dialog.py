"""The Export window: a video (MP4, GIF) or PNG frames of the character playing a clip, and the rig
(.rig.json), a rigged GLB and a retargeted BVH, all from the rig as edited.

The work runs on the Exporter (app/export_control.py; its ExportJob, app/exporting.py, is a worker
thread with its own GL context) with a progress bar and Cancel; the UI keeps drawing. Paths are typed (the native save
dialog fills them where one exists).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from imgui_bundle import imgui

from app.exporting import FORMAT_LABELS, VIDEO_FORMATS, VideoSettings
from drive_core.workflows.animate import CAMERA_MODES
from drive_core.errors import DriveValueError

if TYPE_CHECKING:
    from app.export_control import Exporter

WINDOW = "Export"
VIDEO_PATH_FIELD = "Output##video"
RIG_PATH_FIELD = "Output##rig"
SIZES = ((480, 480), (640, 640), (720, 720), (1280, 720), (1920, 1080))
FPS_CHOICES = (12, 24, 30, 60)
EXTENSIONS = {"mp4": ".mp4", "gif": ".gif", "png": ""}


class ExportDialog:
    """What the window's fields hold between frames; `open` shows the window."""

    def __init__(self):
        self.open = False
        self.format = "mp4"
        self.video_path = ""
        self.size_index = 1
        self.fps_index = 1
        self.camera = "front"
        self.background = [0.0, 0.0, 0.0]
        self.transparent = False
        self.whole_clip = True
        self.seconds = 1.0
        self.clip_index = 0
        self._clip_chosen = False  # picked here: no longer follows the Motion panel's clip
        self.rig_path = ""

    def show(self, exporter: "Exporter") -> None:
        """Open the window with paths beside the document, when none were typed yet."""
        self.open = True
        source = exporter.source()
        if source is not None:
            stem = source.with_suffix("")
            if not self.video_path:
                self.video_path = str(stem) + "_" + "anim" + EXTENSIONS[self.format]
            if not self.rig_path:
                self.rig_path = str(stem)

    def settings(self, exporter: "Exporter") -> VideoSettings:
        """The video settings as the fields hold them (DriveValueError for bad ones)."""
        clip = self.settings_clip(exporter)
        if clip is None:
            raise DriveValueError("no motion clip to export: add a BVH to the clip library")
        return VideoSettings(Path(self.video_path.strip()).expanduser(), self.format, clip, SIZES[self.size_index],
                             float(FPS_CHOICES[self.fps_index]), self.camera, tuple(self.background),
                             self.transparent and self.format == "png",
                             None if self.whole_clip else float(self.seconds))

    # ------------------------------------------------------------------ drawing
    def draw(self, exporter: "Exporter") -> None:
        if not self.open:
            return
        visible, self.open = imgui.begin(WINDOW, self.open, imgui.WindowFlags_.always_auto_resize)
        if visible:
            job = exporter.job
            ready = exporter.ready
            if not ready:
                imgui.text_disabled("Open splats and predict or load a rig to export")
            imgui.begin_disabled(not ready or job.busy)
            self._video(exporter)
            imgui.end_disabled()
            self._progress(job)
            imgui.begin_disabled(not ready or job.busy)
            imgui.separator_text("Rig")
            self._rig(exporter)
            imgui.end_disabled()
        imgui.end()

    @staticmethod
    def _progress(job) -> None:
        """The export in flight: what, how far, and Cancel (under the Export video button)."""
        if not job.busy:
            return
        text = "cancelling..." if job.cancelling else f"{Path(job.label).name}: {job.progress:.0%}"
        cancel_w = imgui.calc_text_size("Cancel").x + 2 * imgui.get_style().frame_padding.x
        imgui.progress_bar(job.progress if job.progress > 0 else -imgui.get_time(),
                           (-cancel_w - imgui.get_style().item_spacing.x, 0.0), text)
        imgui.same_line()
        imgui.begin_disabled(job.cancelling)
        if imgui.button("Cancel##export"):
            job.cancel()
        imgui.end_disabled()

    def _video(self, exporter: "Exporter") -> None:
        imgui.separator_text("Video")
        clips = exporter.clip_library()
        names = [c.stem for c in clips]
        self.clip_index = min(self.clip_index, max(len(clips) - 1, 0))
        current = exporter.current_clip()
        if current in clips and not self._clip_chosen:
            self.clip_index = clips.index(current)
        if imgui.begin_combo("Clip", names[self.clip_index] if names else "(none)"):
            for i, name in enumerate(names):
                if imgui.selectable(f"{name}##clip{i}", i == self.clip_index)[0]:
                    self.clip_index, self._clip_chosen = i, True
            imgui.end_combo()
        for fmt in VIDEO_FORMATS:
            if imgui.radio_button(FORMAT_LABELS[fmt], self.format == fmt) and self.format != fmt:
                self._set_format(fmt)
            if fmt != VIDEO_FORMATS[-1]:
                imgui.same_line()
        _, self.video_path = imgui.input_text(VIDEO_PATH_FIELD, self.video_path)
        imgui.set_item_tooltip("A folder for PNG frames (frame_0000.png ...)" if self.format == "png"
                               else f"The {self.format.upper()} file to write")
        w, h = SIZES[self.size_index]
        if imgui.begin_combo("Size", f"{w} x {h}"):
            for i, (sw, sh) in enumerate(SIZES):
                if imgui.selectable(f"{sw} x {sh}", i == self.size_index)[0]:
                    self.size_index = i
            imgui.end_combo()
        if imgui.begin_combo("FPS", str(FPS_CHOICES[self.fps_index])):
            for i, fps in enumerate(FPS_CHOICES):
                if imgui.selectable(str(fps), i == self.fps_index)[0]:
                    self.fps_index = i
            imgui.end_combo()
        if imgui.begin_combo("Camera", self.camera):
            for mode in CAMERA_MODES:
                if imgui.selectable(mode, mode == self.camera)[0]:
                    self.camera = mode
            imgui.end_combo()
        imgui.begin_disabled(self.transparent and self.format == "png")
        _, self.background = imgui.color_edit3("Background", self.background)
        imgui.end_disabled()
        if self.format == "png":
            _, self.transparent = imgui.checkbox("Transparent background", self.transparent)
        _, self.whole_clip = imgui.checkbox("Whole clip", self.whole_clip)
        if not self.whole_clip:
            imgui.same_line()
            imgui.set_next_item_width(120)
            _, self.seconds = imgui.input_float("Seconds", self.seconds, 0.5, 1.0, "%.1f")
            self.seconds = max(self.seconds, 1.0 / FPS_CHOICES[self.fps_index])
        if imgui.button("Export video"):
            exporter.export_video(lambda: self.settings(exporter))

    def _set_format(self, fmt: str) -> None:
        """Switch format, keeping the typed name with the new extension."""
        path = self.video_path.strip()
        if path:
            p = Path(path)
            base = p.with_suffix("") if p.suffix.lower() in (".mp4", ".gif") else p
            self.video_path = str(base) + EXTENSIONS[fmt]
        self.format = fmt

    def _rig(self, exporter: "Exporter") -> None:
        _, self.rig_path = imgui.input_text(RIG_PATH_FIELD, self.rig_path)
        imgui.set_item_tooltip("Path without extension: NAME.rig.json, NAME.glb and NAME.bvh are written from it")
        if imgui.button("Rig (.rig.json)"):
            exporter.export_rig_file(self.rig_path.strip())
        imgui.same_line()
        if imgui.button("GLB"):
            exporter.export_glb_file(self.rig_path.strip(), self.settings_clip(exporter))
        imgui.same_line()
        imgui.begin_disabled(not exporter.clip_library())
        if imgui.button("BVH"):
            exporter.export_bvh_file(self.rig_path.strip(), self.settings_clip(exporter))
        imgui.end_disabled()
        imgui.text_disabled("GLB and BVH carry the clip chosen above")

    def settings_clip(self, exporter: "Exporter") -> Path | None:
        clips = exporter.clip_library()
        return clips[min(self.clip_index, len(clips) - 1)] if clips else None

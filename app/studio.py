"""The studio: wires AppState, the background loader and the viewport into HelloImGui callbacks.

Life cycle (HelloImGui): `post_init` creates the moderngl context and GL resources,
`pre_new_frame` collects finished loads, rig predictions, dropped files and dialog answers and
uploads to the GPU, the dockable windows draw the viewport (with the skeleton overlay) and
panels, `before_exit` releases GL resources.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

import moderngl
from imgui_bundle import hello_imgui, imgui
from imgui_bundle import portable_file_dialogs as pfd

from app import panels
from app.loader import BackgroundLoader
from app.playback import Playback, bake_clip, bundled_clips
from app.rigging import RigJob
from app.state import AppState
from app.viewport import Viewport
from app.worker import BackgroundTask
from drive_core.errors import DriveError
from drive_core.io.mesh import MESH_EXTENSIONS
from drive_core.resources import asset_path

FILE_FILTERS = ["Splats and meshes", " ".join(sorted({"*.ply", "*.splat", *(f"*{e}" for e in MESH_EXTENSIONS)})),
                "All files", "*"]
RIG_FILTERS = ["Rig files", "*.rig.json", "All files", "*"]
LINUX_DIALOG_HELPERS = ("zenity", "matedialog", "qarma", "kdialog")  # what portable-file-dialogs runs
DEFAULT_STEPS = 0  # 0: each diffusion model's own default (drive_core.rigging.rigger.DEFAULT_STEPS)
STEPS_RANGE = (0, 50)
RIG_ERROR = "Cannot rig"


def native_dialog_available() -> bool:
    """portable-file-dialogs needs a helper program on Linux; Windows and macOS always have one."""
    return sys.platform in ("win32", "darwin") or any(shutil.which(h) for h in LINUX_DIALOG_HELPERS)


def bundled_demo() -> Path | None:
    """The demo character shipped in assets/, or None when this install has none."""
    try:
        path = asset_path("demo", "demo_character.ply")
    except DriveError:
        return None
    return path if path.is_file() else None


class Studio:
    """The running application.

    initial_path: a file to open once the window is up (None: nothing).
    sort: the renderer's initial depth sort, "gpu" or "cpu".
    exit_after_frames: quit after this many frames drawn once loading has settled (smoke runs,
        screenshots); None runs until the user quits.
    """

    def __init__(self, initial_path: Path | None = None, sort: str = "gpu", exit_after_frames: int | None = None,
                 initial_rig: Path | None = None):
        self.state = AppState()
        self.loader = BackgroundLoader()
        self.baker = BackgroundTask("drive-bake")
        self.rigging = RigJob()
        self.rig_steps = DEFAULT_STEPS
        self.rig_seed = 0
        self.show_skeleton = True
        self.xray = True
        self.typed_save = ""
        self._bake_rig_revision = -1  # the rig a bake in flight was made for
        self._overlay: tuple | None = None  # (key, skeleton in the studio's frame)
        self.playback = Playback()
        self.clips = bundled_clips()
        self.initial_rig = initial_rig  # loaded once the initial file has opened
        self.typed_rig = ""
        self.typed_bvh = ""
        self.viewport: Viewport | None = None
        self.initial_path = initial_path
        self.initial_sort = sort
        self.demo_path = bundled_demo()
        self.native_dialog = native_dialog_available()
        self.typed_path = ""
        self.focus_path_input = False
        self.stats_drawn_frame = -1
        self.exit_after_frames = exit_after_frames
        self.settled_frames = 0
        self.settled_span: tuple[float, float] | None = None  # perf_counter at the first and last settled frame
        self.last_timings: dict[str, float] | None = None  # median stage ms at exit, when measured
        self._uploaded_revision = 0
        self._bound_rig_revision = 0
        self._dropped: list[str] = []
        self._dialog: pfd.open_file | None = None
        self._save_dialog: pfd.save_file | None = None

    # ------------------------------------------------------------------ actions
    def open(self, path: str | os.PathLike) -> None:
        """Start loading `path` in the background (ignored while another load runs)."""
        if self.loader.start(path):
            self.state.status = f"Loading {path}..."

    def load_rig(self, path: str | os.PathLike) -> None:
        """Load the rig for the open splats; a bad file or count mismatch shows the error and
        keeps the current document (and rig)."""
        try:
            self.state.load_rig(path)
        except DriveError as exc:
            self.state.report_error(str(exc))

    def bake(self, bvh_path: str | os.PathLike) -> None:
        """Retarget and bake a BVH onto the rig in the background (ignored while a bake runs)."""
        rig = self.state.rig
        if rig is None:
            return
        path = Path(bvh_path).expanduser()
        if self.baker.start(str(path), lambda: bake_clip(rig, path)):
            self._bake_rig_revision = self.state.rig_revision
            self.state.status = f"Baking {path.name}..."

    def predict_rig(self) -> None:
        """Rig the shown splats on the worker with the panel's steps and seed (ignored while a
        prediction runs or with no document)."""
        if self.state.document is None or self.rigging.busy:
            return
        request = self.state.rig_request(self.rig_steps, self.rig_seed)
        if self.rigging.start(request):
            if not self.typed_save.strip():
                src = self.state.document.source
                self.typed_save = str(src.with_name(src.stem + ".rig.json"))
            self.state.status = f"Rigging {self.state.document.source.name} (seed {request.seed})..."

    def resample_rig(self) -> None:
        """Another skeleton from the diffusion models: the next seed, then predict."""
        if self.state.document is None or self.rigging.busy:
            return
        self.rig_seed += 1
        self.predict_rig()

    def cancel_rig(self) -> None:
        self.rigging.cancel()

    def save_rig(self, path: str | os.PathLike) -> None:
        """Write the current rig (NAME.rig.json + .rig.npz); a failure shows the error popup."""
        try:
            saved = self.state.save_rig(path)
        except DriveError as exc:
            self.state.report_error(str(exc), "Cannot save rig")
            return
        self.typed_save = str(saved)

    def browse_save(self) -> None:
        """The native save dialog (only where one exists: `native_dialog`)."""
        if self.native_dialog and self._save_dialog is None:
            self._save_dialog = pfd.save_file("Save rig", self.typed_save.strip() or str(Path.cwd()), RIG_FILTERS)

    def overlay_skeleton(self):
        """The rig's skeleton in the studio's frame (the shown splats'), or None; cached."""
        rig, doc = self.state.rig, self.state.document
        if rig is None or doc is None:
            return None
        key = (self.state.rig_revision, self.state.revision)
        if self._overlay is None or self._overlay[0] != key:
            self._overlay = (key, rig.skeleton.transformed(doc.orientation))
        return self._overlay[1]

    def browse(self) -> None:
        """The native open dialog where one exists, else focus the typed-path field."""
        if self.native_dialog:
            if self._dialog is None:
                self._dialog = pfd.open_file("Open splats", str(Path.cwd()), FILE_FILTERS)
        else:
            hello_imgui.get_runner_params().docking_params.focus_dockable_window("File")
            self.focus_path_input = True

    def on_drop(self, _window, paths: list[str]) -> None:
        """GLFW drop callback (runs on the main thread inside event polling)."""
        self._dropped.extend(paths)

    # ------------------------------------------------------------------ HelloImGui callbacks
    def post_init(self) -> None:
        ctx = moderngl.create_context(require=430)
        self.viewport = Viewport(ctx, sort=self.initial_sort)
        self.viewport.always_render = self.exit_after_frames is not None  # frame-rate runs time the renderer
        self._install_drop_callback()
        if self.initial_path is not None:
            self.open(self.initial_path)

    def before_exit(self) -> None:
        self.loader.shutdown()
        self.baker.shutdown()
        self.rigging.shutdown()
        if self.viewport is not None:
            if len(self.viewport.timings):
                self.last_timings = {f: self.viewport.timings.median(f) for f in ("prepare_ms", "sort_ms", "draw_ms")}
            self.viewport.release()
            self.viewport = None

    def pre_new_frame(self) -> None:
        """Per-frame bookkeeping on the main thread, before any window draws."""
        self._take_load_result()
        if self._dropped and not self.loader.busy:
            self.open(self._dropped.pop(0))
        if self._dialog is not None and self._dialog.ready(0):
            chosen, self._dialog = self._dialog.result(), None
            if chosen:
                self.open(chosen[0])
        if self._save_dialog is not None and self._save_dialog.ready(0):
            chosen, self._save_dialog = self._save_dialog.result(), None
            if chosen:
                self.save_rig(chosen)
        self._take_rig_result()
        if self.state.revision != self._uploaded_revision:
            self.viewport.set_gaussians(self.state.document.gaussians)
            self._uploaded_revision = self.state.revision
            self._bound_rig_revision = -1  # the upload dropped the skin
        self._update_pose()
        self._count_settled_frame()

    def show_gui(self) -> None:
        """Drawn every frame outside the dockable windows: shortcuts and the error popup."""
        io = imgui.get_io()
        if not io.want_text_input and imgui.is_key_chord_pressed(imgui.Key.mod_ctrl | imgui.Key.o):
            self.browse()
        panels.error_popup(self)

    def show_viewport(self) -> None:
        """The "Viewport" dockable window (begin/end are ours so the image fills it edge to edge)."""
        imgui.push_style_var(imgui.StyleVar_.window_padding, (0.0, 0.0))
        visible = imgui.begin("Viewport", None, imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse)[0]
        imgui.pop_style_var()
        if visible:
            measure = self.stats_drawn_frame >= imgui.get_frame_count() - 1
            self.viewport.draw(measure)
            skeleton = self.overlay_skeleton() if self.show_skeleton else None
            if skeleton is not None and self.viewport.has_splats:
                self.viewport.draw_skeleton(skeleton.positions, skeleton.parents, skeleton.groups, self.xray)
            if imgui.is_window_hovered() and not imgui.get_io().want_text_input and imgui.is_key_pressed(imgui.Key.f):
                self.viewport.frame()
            if self.loader.busy:
                imgui.set_cursor_pos((8.0, 8.0))
                imgui.text(f"Loading {self.loader.path.name}...")
        imgui.end()

    # ------------------------------------------------------------------ internals
    def _take_load_result(self) -> None:
        result = self.loader.poll()
        if result is None:
            return
        if result.error is not None:
            self.state.report_error(result.error)
            return
        try:
            self.state.open_document(result.path, result.gaussians)
        except DriveError as exc:
            self.state.report_error(str(exc))
            return
        self.state.status += f" in {result.seconds:.2f} s"
        if self.initial_rig is not None:
            rig, self.initial_rig = self.initial_rig, None
            self.load_rig(rig)

    def _take_rig_result(self) -> None:
        """Collect a finished prediction (a stale one is discarded, an error keeps the current
        rig); stop a run whose file was closed meanwhile."""
        request = self.rigging.request
        if request is not None and not self.state.is_current(request):
            self.rigging.cancel()
        done = self.rigging.poll()
        if done is None:
            return
        if done.error is not None:
            self.state.report_error(f"Rigging failed: {done.error}", RIG_ERROR)
            return
        outcome = done.outcome
        if outcome.cancelled:
            self.state.status = ("Rigging cancelled" if self.state.is_current(outcome.request)
                                 else "Discarded a rig predicted for a file that is no longer open")
            return
        result = outcome.result
        try:
            self.state.accept_predicted_rig(outcome.request, result.rig, result.timings, result.warnings,
                                            outcome.load_seconds)
        except DriveError as exc:
            self.state.report_error(f"Rigging failed: {exc}", RIG_ERROR)

    def _take_bake_result(self) -> None:
        result = self.baker.poll()
        if result is None:
            return
        if result.error is not None:
            self.state.report_error(result.error, "Cannot bake motion")
        elif self.state.rig is not None and self._bake_rig_revision == self.state.rig_revision:
            # (a rig dropped or replaced while baking: the clip is stale)
            self.playback.set_clip(result.value)
            self.state.status = f"Baked {Path(result.label).name}: {result.value.frames} frames in {result.seconds:.2f} s"

    def _update_pose(self) -> None:
        """Bind the rig's skin when it changed, collect bakes, move the play head and hand the
        current frame's matrices to the viewport (it re-renders only when the pose changed)."""
        rig = self.state.rig
        if self.state.rig_revision != self._bound_rig_revision:
            self.playback.clear()
            self.viewport.set_skin(*((rig.skin.joint_index, rig.skin.joint_weight) if rig is not None else (None,)))
            self._bound_rig_revision = self.state.rig_revision
        self._take_bake_result()
        self.playback.advance(imgui.get_io().delta_time)
        doc = self.state.document
        self.viewport.set_pose(self.playback.pose_key,
                               self.playback.matrices(doc.orientation if doc is not None else None))

    def _install_drop_callback(self) -> None:
        if hello_imgui.get_runner_params().platform_backend_type != hello_imgui.PlatformBackendType.glfw:
            return
        # imported here: imgui_bundle has by now pointed pyGLFW at its own libglfw, so the
        # window pointer below belongs to the same GLFW instance
        import glfw
        from imgui_bundle import glfw_utils

        glfw.set_drop_callback(glfw_utils.glfw_window_hello_imgui(), self.on_drop)

    def _count_settled_frame(self) -> None:
        """Count frames once nothing is loading, and quit after `exit_after_frames` of them."""
        if (self.exit_after_frames is None or self.loader.busy or self.baker.busy or self.rigging.busy
                or self.state.revision != self._uploaded_revision):
            return
        now = time.perf_counter()
        self.settled_span = (now, now) if self.settled_span is None else (self.settled_span[0], now)
        self.settled_frames += 1
        if self.settled_frames > self.exit_after_frames:
            hello_imgui.get_runner_params().app_shall_exit = True

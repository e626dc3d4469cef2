"""The studio: wires the views' interfaces, the background jobs and the viewport into HelloImGui
callbacks.

The views take only the interfaces they use: the open work (DocumentState, app/document_state.py:
the file, the rig, the selection, the undo history), the rig prediction (RigPrediction,
app/rig_prediction.py), the clip and its playback (MotionControl, app/motion_control.py), the
exports (Exporter, app/export_control.py), the file opening (FileOpener, app/file_opener.py), the
display toggles (ViewSettings, app/view_settings.py) and the work files (WorkFiles,
app/work_files.py).

Life cycle (HelloImGui): `post_init` creates the moderngl context and GL resources,
`pre_new_frame` collects finished loads, rig predictions, re-skins, bakes, exports, dropped files
and dialog answers and uploads to the GPU, the dockable windows draw the viewport (with the
skeleton overlay and the joint gizmo, app/viewport_window.py), the Outliner, the Inspector and the
panels, `show_gui` handles shortcuts and modals, `before_exit` releases GL resources and keeps
unsaved rig work as a recovery copy.

After an edit the skin is stale: a ReskinJob (app/reskin.py) recomputes it in the background,
debounced, and `AppState.apply_skin` installs it.

Frames: HelloImGui idles (waits for input, at most 1 / fps_idle seconds) and the viewport
re-renders the splats only when the view or what it shows changed. While a rig is predicted
the idle rate drops to RIGGING_FPS_IDLE, leaving the cores to the rigging process, which wakes
the UI whenever it reports a stage or its result.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import moderngl
from imgui_bundle import hello_imgui, imgui

from app import panels, project_dialogs
from app.document_state import EDIT_ERROR, DocumentState
from app.export_control import Exporter
from app.export_dialog import ExportDialog
from app.file_opener import FileOpener
from app.gizmo import JointGizmo
from app.inspector import Inspector
from app.loader import BackgroundLoader
from app.motion_control import MotionControl
from app.native_dialogs import NativeDialogs
from app.outliner import Outliner
from app.overlays import heat_colors, joint_weights
from app.preferences import Preferences
from app.reskin import ReskinJob
from app.rig_prediction import RigPrediction
from app.splat_variant import SplatVariant
from app.state import AppState
from app.view_settings import ViewSettings
from app.viewport import Viewport
from app.viewport_window import show_viewport
from app.work_files import WorkFiles
from drive_core.errors import DriveError
from drive_core.io.motion_file import is_motion_file

RIGGING_FPS_IDLE = 3.0  # frames per second without input while a rig is predicted


class Studio:
    """The running application.

    initial_path: a file to open once the window is up (None: nothing).
    sort: the renderer's initial depth sort, "gpu" or "cpu".
    exit_after_frames: quit after this many frames drawn once loading has settled (smoke runs,
        screenshots); None runs until the user quits.
    persist: read and write preferences and recovery copies (off for smoke runs).
    orbit_px: turn the camera by this much of a drag every frame (frame-rate runs of a moving view).
    """

    def __init__(self, initial_path: Path | None = None, sort: str = "gpu", exit_after_frames: int | None = None,
                 initial_rig: Path | None = None, persist: bool = True, auto_rig: bool = False,
                 autoplay: Path | None = None, orbit_px: float = 0.0):
        self.state = AppState()
        self.orbit_px = orbit_px
        self.outliner, self.inspector, self.export_dialog = Outliner(), Inspector(), ExportDialog()
        self.gizmo = JointGizmo()
        self.document = DocumentState(self.state, reveal=self.outliner.reveal, rig_replaced=self._rig_replaced,
                                      history_moved=self.gizmo.reset)
        self.prediction = RigPrediction(self.document, wake=hello_imgui.request_refresh)
        self.motion = MotionControl(self.document)
        self.reskin = ReskinJob()
        prefs = Preferences.load() if persist else Preferences()
        self.settings = ViewSettings.from_prefs(prefs)
        loader = BackgroundLoader()
        self.files = WorkFiles(prefs, self.settings, self.document, loader, self.motion, self._camera_dict, persist)
        self.dialogs = NativeDialogs()
        self.opener = FileOpener(self.state, self.dialogs, loader, self.files.open_project)
        self.exporter = Exporter(self.state, self.files.clip_library, self.motion.current_clip)
        self.variant = SplatVariant()
        self.viewport: Viewport | None = None
        self.initial_path = initial_path
        self.initial_sort = sort
        self.initial_rig = initial_rig  # loaded once the initial file has opened
        self.auto_rig = auto_rig  # predict a rig once the initial file has opened without one
        self.autoplay = autoplay  # a BVH to bake and play once there is a rig
        self.exit_after_frames = exit_after_frames
        self.settled_frames = 0
        self.settled_span: tuple[float, float] | None = None  # perf_counter at the first and last settled frame
        self.last_timings: dict[str, float] | None = None  # median stage ms at exit, when measured
        self._uploaded_revision = 0
        self._bound_skin_revision = -1
        self._dropped: list[str] = []
        self._fps_idle: float | None = None  # the idle rate to restore once the rig prediction ends

    def _rig_replaced(self) -> None:
        """A different rig (or none): no pose preview, gizmo drag or clip."""
        self.gizmo.reset()
        self.motion.clear()

    def _camera_dict(self) -> dict:
        return self.viewport.camera_dict() if self.viewport is not None else {}

    def _take_dialogs(self) -> None:
        for purpose, chosen in self.dialogs.answers():
            if purpose == "open":
                self.opener.open(chosen[0])
            elif purpose == "save-rig":
                self.document.save_rig(chosen[0])
            elif purpose == "clip":
                for path in chosen:
                    self.files.add_clip(path)
            elif purpose == "open-project":
                self.files.open_project(chosen[0])
            elif purpose == "save-project":
                self.files.save_project(chosen[0])
            elif purpose == "source":
                self.files.typed_source = chosen[0]

    def on_drop(self, _window, paths: list[str]) -> None:
        """GLFW drop callback (runs on the main thread inside event polling)."""
        self._dropped.extend(paths)

    def _take_dropped(self) -> None:
        """Motion files (.bvh, .vrma) join the clip library (and play when there is a rig); others open."""
        while self._dropped:
            path = self._dropped[0]
            if is_motion_file(path):
                self._dropped.pop(0)
                self.files.add_clip(path)
                self.motion.bake(path)
            elif not self.opener.busy:
                self.opener.open(self._dropped.pop(0))
            else:
                return

    # ------------------------------------------------------------------ HelloImGui callbacks
    def post_init(self) -> None:
        ctx = moderngl.create_context(require=430)
        self.viewport = Viewport(ctx, sort=self.initial_sort)
        self.viewport.always_render = self.exit_after_frames is not None  # frame-rate runs time the renderer
        self.viewport.auto_orbit_px = self.orbit_px
        self._install_drop_callback()
        self.files.check_recovery()
        if self.initial_path is not None:
            self.opener.open(self.initial_path)

    def before_exit(self) -> None:
        self.files.at_exit()
        self.opener.loader.shutdown()
        self.motion.shutdown()
        self.prediction.shutdown()
        self.reskin.shutdown()
        self.exporter.shutdown()
        if self.viewport is not None:
            if len(self.viewport.timings):
                self.last_timings = {f: self.viewport.timings.median(f) for f in ("prepare_ms", "sort_ms", "draw_ms")}
            self.viewport.release()
            self.viewport = None

    def pre_new_frame(self) -> None:
        """Per-frame bookkeeping on the main thread, before any window draws."""
        self._take_load_result()
        self._take_dropped()
        self._take_dialogs()
        self.prediction.take_result()
        self._pace_frames()
        self._start_up()
        self._take_reskin()
        self.exporter.take_result()
        if self.state.revision != self._uploaded_revision:
            self.viewport.set_gaussians(self.state.document.gaussians)
            self._uploaded_revision = self.state.revision
            self._bound_skin_revision = -1  # the upload dropped the skin
            self.variant.uploaded(self.state.revision)
            if self.files.pending_camera is not None:
                self.viewport.restore_camera(self.files.pending_camera)
                self.files.pending_camera = None
        self._update_pose()
        self._update_variant()
        self.files.autosave()
        self._count_settled_frame()

    def show_gui(self) -> None:
        """Drawn every frame outside the dockable windows: shortcuts, the export window, modals."""
        self._shortcuts()
        self.export_dialog.draw(self.exporter)
        panels.error_popup(self.state)
        project_dialogs.recovery_modal(self.files)
        project_dialogs.locate_source_modal(self.files, self.dialogs)
        project_dialogs.project_path_modal(self.files)

    def views(self) -> dict[str, Callable[[], None]]:
        """Each dockable window's draw function by its label, and the "menus" and "status" bars',
        every one given only the interfaces it uses."""
        return {
            "menus": lambda: panels.main_menus(self.opener, self.files, self.document, self.settings,
                                               lambda: self.export_dialog.show(self.exporter)),
            "status": lambda: panels.status_bar(self.state, self.opener, self.prediction, self.exporter, self.reskin),
            "Viewport": lambda: show_viewport(self.viewport, self.document, self.motion, self.settings, self.gizmo,
                                              self.opener),
            "File": lambda: panels.file_panel(self.opener, self.document, self.motion.baking or self.prediction.busy),
            "Outliner": lambda: self.outliner.draw(self.document),
            "View": lambda: panels.view_panel(self.state, self.viewport),
            "Rig": lambda: panels.rig_panel(self.prediction, self.document, self.settings, self.dialogs),
            "Inspector": lambda: self.inspector.draw(self.document, self.settings),
            "Stats": lambda: panels.stats_panel(self.state, self.viewport),
            "Motion": lambda: panels.motion_panel(self.motion, self.files, self.dialogs),
        }

    def _shortcuts(self) -> None:
        io = imgui.get_io()
        if io.want_text_input:
            return
        ctrl = imgui.Key.mod_ctrl
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.o):
            self.opener.browse()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.s):
            self.files.save_project()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.z):
            self.document.undo()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.mod_shift | imgui.Key.z) or imgui.is_key_chord_pressed(
                ctrl | imgui.Key.y):
            self.document.redo()
        if imgui.is_key_pressed(imgui.Key.delete, repeat=False) and self.document.selected_joint is not None \
                and not imgui.is_any_item_active():
            self.document.delete_joint()

    # ------------------------------------------------------------------ internals
    def _take_load_result(self) -> None:
        result = self.opener.loader.poll()
        if result is None:
            return
        if result.error is not None:
            self.state.report_error(result.error)
            return
        if self.files.take_loaded(result.path, result.gaussians):
            return
        try:
            self.state.open_document(result.path, result.gaussians)
        except DriveError as exc:
            self.state.report_error(str(exc))
            return
        self.document.rig_replaced()
        self.files.remember_file(result.path)
        self.state.status += f" in {result.seconds:.2f} s"
        if self.initial_rig is not None:
            rig, self.initial_rig = self.initial_rig, None
            self.document.load_rig(rig)

    def _take_reskin(self) -> None:
        """Ask for new skin weights while the skin is stale; install a finished run's."""
        request = self.state.skin_request()
        if request is not None:
            self.reskin.request(*request)
        result = self.reskin.poll()
        if result is None:
            return
        if result.error is not None:
            self.state.report_error(f"Re-skinning failed: {result.error}", EDIT_ERROR)
        elif result.skin is not None:
            self.state.apply_skin(result.revision, result.skin)

    def _start_up(self) -> None:
        """The command line's --auto-rig and --play: rig the opened file, then bake and play the clip."""
        if self.opener.busy or self.state.document is None or self.prediction.busy:
            return
        if self.auto_rig and self.initial_rig is None:  # once the --rig given (if any) has loaded
            self.auto_rig = False
            if self.state.rig is None:
                self.prediction.predict()
        elif self.autoplay is not None and self.state.rig is not None and not self.motion.baking:
            clip, self.autoplay = self.autoplay, None
            self.motion.bake(clip, play=True)

    def _pace_frames(self) -> None:
        """Idle at RIGGING_FPS_IDLE while a rig is predicted, at the usual rate otherwise."""
        idling = hello_imgui.get_runner_params().fps_idling
        if self.prediction.busy and self._fps_idle is None:
            self._fps_idle = idling.fps_idle
            idling.fps_idle = min(idling.fps_idle, RIGGING_FPS_IDLE) if idling.fps_idle > 0 else 0.0
        elif not self.prediction.busy and self._fps_idle is not None:
            idling.fps_idle, self._fps_idle = self._fps_idle, None

    def _update_pose(self) -> None:
        """Bind the rig's skin when it changed and hand the motion's pose (with the pose
        preview) to the viewport."""
        rig = self.state.rig
        if self.state.skin_revision != self._bound_skin_revision:
            self.viewport.set_skin(*((rig.skin.joint_index, rig.skin.joint_weight) if rig is not None
                                     and rig.skin is not None else (None,)))
            self._bound_skin_revision = self.state.skin_revision
        self.viewport.set_pose(*self.motion.update(imgui.get_io().delta_time))

    def _update_variant(self) -> None:
        """Show the selected joint's weights as a heat map and/or the splat centres as points,
        or the splats themselves."""
        doc, rig, joint = self.state.document, self.state.rig, self.document.selected_joint
        if doc is None or not self.viewport.has_splats:
            return
        heat = self.settings.show_weights and rig is not None and rig.skin is not None and joint is not None
        self.variant.update(self.viewport, doc.gaussians, self.state.revision, self.settings.show_points,
                            (self.state.skin_revision, joint) if heat else None,
                            lambda: heat_colors(joint_weights(rig.skin.joint_index, rig.skin.joint_weight, joint)))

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
        if (self.exit_after_frames is None or self.opener.busy or self.motion.baking or self.prediction.busy
                or self.state.revision != self._uploaded_revision):
            return
        now = time.perf_counter()
        self.settled_span = (now, now) if self.settled_span is None else (self.settled_span[0], now)
        self.settled_frames += 1
        if self.settled_frames > self.exit_after_frames:
            hello_imgui.get_runner_params().app_shall_exit = True

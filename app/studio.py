"""The studio: wires AppState, the background jobs and the viewport into HelloImGui callbacks.

Life cycle (HelloImGui): `post_init` creates the moderngl context and GL resources,
`pre_new_frame` collects finished loads, rig predictions, re-skins, bakes, exports, dropped files
and dialog answers and uploads to the GPU, the dockable windows draw the viewport (with the
skeleton overlay and the joint gizmo, app/viewport_window.py), the Outliner, the Inspector and the
panels, `show_gui` handles shortcuts and modals, `before_exit` releases GL resources and keeps
unsaved rig work as a recovery copy.

Editing goes through `AppState.edit` (the RigEditor, app/editing.py) via `Studio.edit`, which
shows a refused edit in the error popup and keeps going. After an edit the skin is stale: a
ReskinJob (app/reskin.py) recomputes it in the background, debounced, and `AppState.apply_skin`
installs it. A baked clip belongs to the skeleton and spring settings it was baked for: after an edit it
is dropped and baked again once they stop changing.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path

import moderngl
import numpy as np
from imgui_bundle import hello_imgui, imgui
from imgui_bundle import portable_file_dialogs as pfd

from app import panels, project_dialogs
from app.export_dialog import ExportDialog
from app.exporting import ExportJob, character_as_shown, export_bvh, export_glb, export_rig
from app.gizmo import JointGizmo
from app.inspector import Inspector
from app.loader import BackgroundLoader
from app.outliner import Outliner
from app.overlays import display_variant, heat_colors, joint_weights
from app.playback import Playback, bake_clip
from app.pose_preview import PosePreview
from app.reskin import ReskinJob
from app.rigging import RigJob
from app.state import AppState
from app.viewport import Viewport
from app.viewport_window import show_viewport
from app.work_files import WorkFiles
from app.worker import BackgroundTask
from drive_core.errors import DriveError
from drive_core.io.mesh import MESH_EXTENSIONS
from drive_core.resources import asset_path

FILE_FILTERS = ["Splats and meshes", " ".join(sorted({"*.ply", "*.splat", *(f"*{e}" for e in MESH_EXTENSIONS)})),
                "All files", "*"]
RIG_FILTERS = ["Rig files", "*.rig.json", "All files", "*"]
BVH_FILTERS = ["BVH motion", "*.bvh", "All files", "*"]
PROJECT_FILTERS = ["DRiVE projects", "*.drive", "All files", "*"]
LINUX_DIALOG_HELPERS = ("zenity", "matedialog", "qarma", "kdialog")  # what portable-file-dialogs runs
DEFAULT_STEPS = 0  # 0: each diffusion model's own default (drive_core.rigging.rigger.DEFAULT_STEPS)
STEPS_RANGE = (0, 50)
RIG_ERROR = "Cannot rig"
EDIT_ERROR = "Cannot edit the rig"
EXPORT_ERROR = "Cannot export"
REBAKE_AFTER_S = 0.5  # a clip is baked again once the skeleton stayed unchanged this long


def motion_key(rig) -> tuple:
    """What a baked clip depends on: the skeleton (by identity: edits make new ones, a new skin
    does not) and the spring settings."""
    return rig.skeleton, tuple(sorted(rig.springs.items()))


def same_motion_rig(a: tuple | None, b: tuple | None) -> bool:
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]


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
    persist: read and write preferences and recovery copies (off for smoke runs).
    selected_joint: the joint the Outliner, Inspector and gizmo act on (None: none).
    """

    def __init__(self, initial_path: Path | None = None, sort: str = "gpu", exit_after_frames: int | None = None,
                 initial_rig: Path | None = None, persist: bool = True, auto_rig: bool = False,
                 autoplay: Path | None = None):
        self.state = AppState()
        self.loader = BackgroundLoader()
        self.baker = BackgroundTask("drive-bake")
        self.rigging = RigJob()
        self.reskin = ReskinJob()
        self.exporter = ExportJob()
        self.files = WorkFiles(self, persist)
        prefs = self.files.prefs
        self.rig_steps = DEFAULT_STEPS
        self.rig_seed = 0
        self.show_skeleton, self.xray = prefs.show_skeleton, prefs.xray
        self.show_points, self.mirror_edits = prefs.show_points, prefs.mirror_edits
        self.show_weights = False
        self.selected_joint: int | None = None
        self.outliner, self.inspector, self.export_dialog = Outliner(), Inspector(), ExportDialog()
        self.gizmo, self.preview = JointGizmo(), PosePreview()
        self.base_matrices = None  # (J, 4, 4) the shown clip frame's matrices before the pose preview
        self.typed_save = ""
        self._bake_key: tuple | None = None  # motion_key of the rig a bake in flight was made for
        self._overlay: tuple | None = None  # (key, skeleton in the studio's frame)
        self.playback = Playback()
        self.last_clip: Path | None = None  # the clip last baked (baked again after edits)
        self._rebake = False  # the clip was dropped by an edit: bake it again once edits pause
        self._seen_key: tuple | None = None
        self._skeleton_changed_at = 0.0
        self.initial_rig = initial_rig  # loaded once the initial file has opened
        self.auto_rig = auto_rig  # predict a rig once the initial file has opened without one
        self.autoplay = autoplay  # a BVH to bake and play once there is a rig
        self._play_when_baked = False
        self.typed_rig = ""
        self.typed_bvh = ""
        self.viewport: Viewport | None = None
        self.initial_path = initial_path
        self.initial_sort = sort
        self.demo_path = bundled_demo()
        self.native_dialog = native_dialog_available()
        self.typed_path = ""
        self.focus_path_input = False
        self.pending_camera: dict | None = None  # a project's saved view, applied after its upload
        self.stats_drawn_frame = -1
        self.exit_after_frames = exit_after_frames
        self.settled_frames = 0
        self.settled_span: tuple[float, float] | None = None  # perf_counter at the first and last settled frame
        self.last_timings: dict[str, float] | None = None  # median stage ms at exit, when measured
        self._uploaded_revision = 0
        self._bound_skin_revision = -1
        self._clip_key: tuple | None = None  # motion_key of the rig the shown clip was baked for
        self._variant_key: tuple | None = None
        self._variant_shown = False
        self._dropped: list[str] = []
        self._dialogs: dict[str, object] = {}  # purpose -> a native dialog in flight

    # ------------------------------------------------------------------ documents and rigs
    def open(self, path: str | os.PathLike) -> None:
        """Start loading `path` in the background (ignored while another load runs); a .drive
        file opens as a project."""
        if str(path).endswith(".drive"):
            self.files.open_project(path)
        elif self.loader.start(path):
            self.state.status = f"Loading {path}..."

    def load_rig(self, path: str | os.PathLike) -> None:
        """Load the rig for the open splats; a bad file or count mismatch shows the error and
        keeps the current document (and rig)."""
        try:
            self.state.load_rig(path)
        except DriveError as exc:
            self.state.report_error(str(exc))
            return
        self.on_new_rig()

    def on_new_rig(self) -> None:
        """A different rig (or none): forget the selection, the pose preview and the clip."""
        self.selected_joint = None
        self.preview.clear()
        self.gizmo.reset()
        self.playback.clear()
        self._rebake = False

    def bake(self, bvh_path: str | os.PathLike) -> None:
        """Retarget and bake a BVH onto the rig in the background (ignored while a bake runs)."""
        rig = self.state.rig
        if rig is None:
            return
        path = Path(bvh_path).expanduser()
        if self.baker.start(str(path), lambda: bake_clip(rig, path)):
            self._bake_key = motion_key(rig)
            self.last_clip = path
            self.state.status = f"Baking {path.name}..."

    def reset_pose(self) -> None:
        """Stop, show the rest pose and drop the pose preview."""
        self.playback.reset()
        self.preview.clear()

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

    def overlay_skeleton(self):
        """The rig's skeleton in the studio's frame (the shown splats'), or None; cached."""
        rig, doc = self.state.rig, self.state.document
        if rig is None or doc is None:
            return None
        key = (self.state.rig_revision, self.state.revision)
        if self._overlay is None or self._overlay[0] != key:
            self._overlay = (key, rig.skeleton.transformed(doc.orientation))
        return self._overlay[1]

    def skeleton(self):
        """The rig's skeleton in the file's frame (what the editor edits), or None."""
        rig = self.state.rig
        return rig.skeleton if rig is not None else None

    def clip_library(self) -> list[Path]:
        return self.files.clip_library()

    # ------------------------------------------------------------------ selection and edits
    def select(self, joint: int | None) -> None:
        sk = self.skeleton()
        self.selected_joint = joint if sk is not None and joint is not None and 0 <= joint < len(sk) else None
        self.outliner.reveal(self.selected_joint)

    def edit(self, name: str, *args, title: str = EDIT_ERROR, **kwargs) -> bool:
        """Run the editor's `name` edit (AppState.edit); a refused one shows the error and returns False."""
        try:
            self.state.edit(name, *args, **kwargs)
        except DriveError as exc:
            self.state.report_error(str(exc), title)
            return False
        self._check_selection()
        return True

    def _edit_returning(self, name: str, *args, title: str = EDIT_ERROR):
        try:
            result = self.state.edit(name, *args)
        except DriveError as exc:
            self.state.report_error(str(exc), title)
            return None
        self._check_selection()
        return result

    def add_child(self, joint: int) -> None:
        new = self._edit_returning("add_child", joint, title="Cannot add a joint")
        if new is not None:
            self.select(new)

    def insert_in_bone(self, joint: int) -> None:
        new = self._edit_returning("insert_in_bone", joint, title="Cannot insert a joint")
        if new is not None:
            self.select(new)

    def delete_joint(self, joint: int | None = None) -> None:
        """Delete `joint` (default: the selected one); its parent becomes the selection."""
        joint = self.selected_joint if joint is None else joint
        sk = self.skeleton()
        if joint is None or sk is None:
            return
        parent = sk.names[sk.parents[joint]] if sk.parents[joint] >= 0 else None
        if self.edit("delete", joint, title="Cannot delete the joint"):
            sk = self.skeleton()
            self.select(sk.index(parent) if parent in sk.names else None)

    def snap_to_section(self, joint: int) -> None:
        if self.state.document is not None:
            self.edit("snap_to_section", joint, self.state.document.original.means, title="Cannot snap the joint")

    def mirror_of(self, joint: int) -> int | None:
        editor = self.state.editor
        return editor.mirror_of(joint) if editor is not None else None

    def undo(self) -> None:
        self.gizmo.reset()
        self.state.undo()
        self._check_selection()

    def redo(self) -> None:
        self.gizmo.reset()
        self.state.redo()
        self._check_selection()

    def _check_selection(self) -> None:
        sk = self.skeleton()
        if self.selected_joint is not None and (sk is None or self.selected_joint >= len(sk)):
            self.selected_joint = None

    # ------------------------------------------------------------------ exports
    def _character(self):
        doc, rig = self.state.document, self.state.rig
        if doc is None or rig is None:
            raise DriveError("open splats and predict or load a rig before exporting")
        return character_as_shown(doc.gaussians, rig, doc.orientation)

    def export_video(self, dialog: ExportDialog) -> None:
        try:
            settings = dialog.settings(self)
            character = self._character()
        except DriveError as exc:
            self.state.report_error(str(exc), EXPORT_ERROR)
            return
        if self.exporter.start_video(character, settings):
            self.state.status = f"Exporting {settings.output}..."

    def _export(self, label: str, work) -> None:
        try:
            character = self._character()
        except DriveError as exc:
            self.state.report_error(str(exc), EXPORT_ERROR)
            return
        if self.exporter.start(label, lambda: work(character)):
            self.state.status = f"Exporting {label}..."

    def export_rig_file(self, base: str) -> None:
        rig = self.state.rig
        if base and rig is not None:
            path = Path(base + ".rig.json").expanduser()
            self._export(str(path), lambda c: f"Wrote {export_rig(rig, path)}")

    def export_glb_file(self, base: str, clip: Path | None) -> None:
        if base:
            path = Path(base + ".glb").expanduser()
            self._export(str(path), lambda c: f"Wrote {path} ({export_glb(c, path, clip)['joints']} joints)")

    def export_bvh_file(self, base: str, clip: Path | None) -> None:
        if base and clip is not None:
            path = Path(base + ".bvh").expanduser()
            self._export(str(path), lambda c: f"Wrote {path} ({export_bvh(c, path, clip)} frames)")

    # ------------------------------------------------------------------ native dialogs
    def _ask(self, purpose: str, dialog_factory) -> None:
        if self.native_dialog and purpose not in self._dialogs:
            self._dialogs[purpose] = dialog_factory()

    def browse(self) -> None:
        """The native open dialog where one exists, else focus the typed-path field."""
        if self.native_dialog:
            self._ask("open", lambda: pfd.open_file("Open splats", str(Path.cwd()), FILE_FILTERS))
        else:
            hello_imgui.get_runner_params().docking_params.focus_dockable_window("File")
            self.focus_path_input = True

    def browse_save(self) -> None:
        """The native save dialog (only where one exists: `native_dialog`)."""
        self._ask("save-rig", lambda: pfd.save_file("Save rig", self.typed_save.strip() or str(Path.cwd()),
                                                    RIG_FILTERS))

    def browse_clip(self) -> None:
        self._ask("clip", lambda: pfd.open_file("Add BVH clips", str(Path.cwd()), BVH_FILTERS,
                                                pfd.opt.multiselect))

    def browse_project(self, action: str) -> None:
        """Open or save a project: the native dialog, else the typed-path modal."""
        if not self.native_dialog:
            self.files.ask_project_path(action)
        elif action == "open":
            self._ask("open-project", lambda: pfd.open_file("Open project", str(Path.cwd()), PROJECT_FILTERS))
        else:
            self._ask("save-project", lambda: pfd.save_file("Save project", str(Path.cwd()), PROJECT_FILTERS))

    def browse_source(self) -> None:
        self._ask("source", lambda: pfd.open_file("Locate the source file", str(Path.cwd()), FILE_FILTERS))

    def _take_dialogs(self) -> None:
        for purpose, dialog in list(self._dialogs.items()):
            if not dialog.ready(0):
                continue
            del self._dialogs[purpose]
            chosen = dialog.result()
            if not chosen:
                continue
            first = chosen[0] if isinstance(chosen, list) else chosen
            if purpose == "open":
                self.open(first)
            elif purpose == "save-rig":
                self.save_rig(first)
            elif purpose == "clip":
                for path in chosen:
                    self.files.add_clip(path)
            elif purpose == "open-project":
                self.files.open_project(first)
            elif purpose == "save-project":
                self.files.save_project(first)
            elif purpose == "source":
                self.files.typed_source = first

    def on_drop(self, _window, paths: list[str]) -> None:
        """GLFW drop callback (runs on the main thread inside event polling)."""
        self._dropped.extend(paths)

    def _take_dropped(self) -> None:
        """BVH files join the clip library (and play when there is a rig); others open."""
        while self._dropped:
            path = self._dropped[0]
            if path.lower().endswith(".bvh"):
                self._dropped.pop(0)
                self.files.add_clip(path)
                self.bake(path)
            elif not self.loader.busy:
                self.open(self._dropped.pop(0))
            else:
                return

    # ------------------------------------------------------------------ HelloImGui callbacks
    def post_init(self) -> None:
        ctx = moderngl.create_context(require=430)
        self.viewport = Viewport(ctx, sort=self.initial_sort)
        self.viewport.always_render = self.exit_after_frames is not None  # frame-rate runs time the renderer
        self._install_drop_callback()
        self.files.check_recovery()
        if self.initial_path is not None:
            self.open(self.initial_path)

    def before_exit(self) -> None:
        self.files.at_exit()
        self.loader.shutdown()
        self.baker.shutdown()
        self.rigging.shutdown()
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
        self._take_rig_result()
        self._start_up()
        self._take_reskin()
        self._take_export()
        if self.state.revision != self._uploaded_revision:
            self.viewport.set_gaussians(self.state.document.gaussians)
            self._uploaded_revision = self.state.revision
            self._bound_skin_revision = -1  # the upload dropped the skin
            self._variant_key, self._variant_shown = None, False
            if self.pending_camera is not None:
                self._restore_camera(self.pending_camera)
                self.pending_camera = None
        self._update_pose()
        self._update_variant()
        self.files.autosave()
        self._count_settled_frame()

    def show_gui(self) -> None:
        """Drawn every frame outside the dockable windows: shortcuts, the export window, modals."""
        self._shortcuts()
        self.export_dialog.draw(self)
        panels.error_popup(self)
        project_dialogs.recovery_modal(self)
        project_dialogs.locate_source_modal(self)
        project_dialogs.project_path_modal(self)

    def show_viewport(self) -> None:
        show_viewport(self)

    def _shortcuts(self) -> None:
        io = imgui.get_io()
        if io.want_text_input:
            return
        ctrl = imgui.Key.mod_ctrl
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.o):
            self.browse()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.s):
            self.files.save_project()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.z):
            self.undo()
        if imgui.is_key_chord_pressed(ctrl | imgui.Key.mod_shift | imgui.Key.z) or imgui.is_key_chord_pressed(
                ctrl | imgui.Key.y):
            self.redo()
        if imgui.is_key_pressed(imgui.Key.delete, repeat=False) and self.selected_joint is not None \
                and not imgui.is_any_item_active():
            self.delete_joint()

    # ------------------------------------------------------------------ internals
    def _take_load_result(self) -> None:
        result = self.loader.poll()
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
        self.on_new_rig()
        self.files.remember_file(result.path)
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
            accepted = self.state.accept_predicted_rig(outcome.request, result.rig, result.timings, result.warnings,
                                                       outcome.load_seconds)
        except DriveError as exc:
            self.state.report_error(f"Rigging failed: {exc}", RIG_ERROR)
            return
        if accepted:
            self.on_new_rig()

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

    def _take_export(self) -> None:
        done = self.exporter.poll()
        if done is None:
            return
        if done.error is not None:
            self.state.report_error(done.error, EXPORT_ERROR)
        elif done.cancelled:
            self.state.status = f"Export of {Path(done.label).name} cancelled"
        else:
            self.state.status = f"{done.summary} in {done.seconds:.1f} s"

    def _start_up(self) -> None:
        """The command line's --auto-rig and --play: rig the opened file, then bake and play the clip."""
        if self.loader.busy or self.state.document is None or self.rigging.busy:
            return
        if self.auto_rig and self.initial_rig is None:  # once the --rig given (if any) has loaded
            self.auto_rig = False
            if self.state.rig is None:
                self.predict_rig()
        elif self.autoplay is not None and self.state.rig is not None and not self.baker.busy:
            clip, self.autoplay = self.autoplay, None
            self.bake(clip)
            self._play_when_baked = True

    def _take_bake_result(self) -> None:
        result = self.baker.poll()
        if result is None:
            return
        rig = self.state.rig
        if result.error is not None:
            self.state.report_error(result.error, "Cannot bake motion")
        elif rig is not None and same_motion_rig(motion_key(rig), self._bake_key):
            self.playback.set_clip(result.value)
            self._clip_key = motion_key(rig)
            self.preview.clear()
            clip = result.value
            self.state.status = f"Baked {Path(result.label).name}: {clip.frames} frames in {result.seconds:.2f} s"
            if self._play_when_baked:
                self._play_when_baked = False
                self.playback.play()
        elif rig is not None:  # edited while baking: the clip is stale
            self._rebake = True

    def _update_pose(self) -> None:
        """Bind the rig's skin when it changed, collect bakes, drop a clip baked for another
        skeleton (baking it again once edits pause), move the play head and hand the current
        frame's matrices, with the pose preview, to the viewport."""
        rig = self.state.rig
        now = time.monotonic()
        if self.state.skin_revision != self._bound_skin_revision:
            self.viewport.set_skin(*((rig.skin.joint_index, rig.skin.joint_weight) if rig is not None
                                     and rig.skin is not None else (None,)))
            self._bound_skin_revision = self.state.skin_revision
        key = motion_key(rig) if rig is not None else None
        if key is not None and not same_motion_rig(key, self._seen_key):
            self._seen_key, self._skeleton_changed_at = key, now
        self._take_bake_result()
        if self.playback.clip is not None and (key is None or not same_motion_rig(key, self._clip_key)):
            self.playback.clear()
            self.preview.clear()
            self._rebake = rig is not None
        editor = self.state.editor
        if self._rebake and self.last_clip is not None and rig is not None and not self.baker.busy \
                and not (editor is not None and editor.dragging) and now - self._skeleton_changed_at > REBAKE_AFTER_S:
            self._rebake = False
            self.bake(self.last_clip)
        self.playback.advance(imgui.get_io().delta_time)
        doc = self.state.document
        self.base_matrices = self.playback.matrices(doc.orientation if doc is not None else None)
        sk = self.overlay_skeleton()
        shown = self.base_matrices
        if sk is not None and shown is not None and len(shown) == len(sk):
            shown = self.preview.apply(shown, sk.positions, sk.parents)
        key = self.playback.pose_key
        self.viewport.set_pose(None if key is None else (*key, self.preview.revision), shown)

    def _update_variant(self) -> None:
        """Show the selected joint's weights as a heat map and/or the splat centres as points
        (a recoloured or shrunk copy of the splats), or the splats themselves."""
        doc, rig, vp = self.state.document, self.state.rig, self.viewport
        if doc is None or not vp.has_splats:
            return
        heat = self.show_weights and rig is not None and rig.skin is not None and self.selected_joint is not None
        key = (self.state.revision, (self.state.skin_revision, self.selected_joint) if heat else None, self.show_points)
        if key == self._variant_key:
            return
        self._variant_key = key
        if not heat and not self.show_points:
            if self._variant_shown:
                vp.show_variant(doc.gaussians)
                self._variant_shown = False
            return
        colors = None
        if heat:
            colors = heat_colors(joint_weights(rig.skin.joint_index, rig.skin.joint_weight, self.selected_joint))
        vp.show_variant(display_variant(doc.gaussians, colors, self.show_points))
        self._variant_shown = True

    def _restore_camera(self, camera: dict) -> None:
        c = self.viewport.controller
        try:
            c.target = np.asarray(camera["target"], dtype=np.float64).reshape(3)
            c.distance, c.yaw, c.pitch = float(camera["distance"]), float(camera["yaw"]), float(camera["pitch"])
        except (KeyError, TypeError, ValueError):
            self.viewport.frame()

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

"""The side panels (File, View, Stats, Motion, Rig), the menu bar (File, Edit), the status bar and the error popup.

Each function draws inside the current imgui window and takes only the interfaces it acts on:
the open work (DocumentState), the rig prediction (RigPrediction), the clip and its playback
(MotionControl), file opening (FileOpener), the display toggles (ViewSettings), the work files;
none touches GL directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from imgui_bundle import hello_imgui, imgui

from app.playback import SPEED_RANGE
from app.rig_prediction import DENSITY_GROUPS, GROUP_SLIDERS, PREDICTOR_LABELS, STEPS_RANGE
from app.rig_worker import PREDICTORS
from app.rigging import LOADING_STAGE
from app.state import AXES

if TYPE_CHECKING:
    from app.document_state import DocumentState
    from app.export_control import Exporter
    from app.file_opener import FileOpener
    from app.motion_control import MotionControl
    from app.native_dialogs import NativeDialogs
    from app.reskin import ReskinJob
    from app.rig_prediction import RigPrediction
    from app.state import AppState
    from app.view_settings import ViewSettings
    from app.viewport import Viewport
    from app.work_files import WorkFiles

ERROR_POPUP = "###drive-error"  # the popup's id; its title is `AppState.error_title`
WARNING_COLOR = (1.0, 0.78, 0.3, 1.0)
SAVE_FIELD = "##rig-file"  # the Rig panel's typed save path (no visible label: the button names it)
SORT_MODES = (("GPU", "gpu"), ("CPU", "cpu"))
TWO_COLUMNS_MIN_WIDTH = 480.0  # the Motion panel puts clips beside the transport when this wide


def main_menus(opener: "FileOpener", files: "WorkFiles", document: "DocumentState", settings: "ViewSettings",
               show_export) -> None:
    """The main menu bar: "File", "Edit", then HelloImGui's "View" (window visibility, themes).
    show_export: opens the Export window."""
    busy = opener.busy
    if imgui.begin_menu("File"):
        if imgui.menu_item_simple("Open...", "Ctrl+O", enabled=not busy):
            opener.browse()
        recent = files.prefs.recent_files + files.prefs.recent_projects
        if imgui.begin_menu("Open recent", enabled=bool(recent) and not busy):
            for path in recent:
                if imgui.menu_item_simple(f"{Path(path).name}##{path}"):
                    opener.open(path)
                imgui.set_item_tooltip(path)
            imgui.end_menu()
        if opener.demo_path is not None and imgui.menu_item_simple("Open demo", enabled=not busy):
            opener.open(opener.demo_path)
        imgui.separator()
        if imgui.menu_item_simple("Open project...", enabled=not busy):
            _browse_project(opener.dialogs, files, "open")
        has_doc = document.state.document is not None
        if imgui.menu_item_simple("Save project", "Ctrl+S", enabled=has_doc):
            files.save_project()
        if imgui.menu_item_simple("Save project as...", enabled=has_doc):
            _browse_project(opener.dialogs, files, "save")
        imgui.separator()
        if imgui.menu_item_simple("Export...", enabled=has_doc):
            show_export()
        imgui.separator()
        if imgui.menu_item_simple("Quit"):
            hello_imgui.get_runner_params().app_shall_exit = True
        imgui.end_menu()
    edit_menu(document, settings)
    hello_imgui.show_view_menu(hello_imgui.get_runner_params())


def _browse_project(dialogs: "NativeDialogs", files: "WorkFiles", action: str) -> None:
    """Open or save a project: the native dialog, else the typed-path modal."""
    if not dialogs.available:
        files.ask_project_path(action)
    elif action == "open":
        dialogs.open_project()
    else:
        dialogs.save_project()


def edit_menu(document: "DocumentState", settings: "ViewSettings") -> None:
    """Undo / Redo with the step they undo or redo, and the selected joint's edits."""
    if not imgui.begin_menu("Edit"):
        return
    editor = document.state.editor
    undo, redo = document.undo_label(), document.redo_label()
    if imgui.menu_item_simple(f"Undo {undo}" if undo else "Undo", "Ctrl+Z", enabled=undo is not None):
        document.undo()
    if imgui.menu_item_simple(f"Redo {redo}" if redo else "Redo", "Ctrl+Shift+Z", enabled=redo is not None):
        document.redo()
    imgui.separator()
    joint, sk = document.selected_joint, document.skeleton()
    has = joint is not None and editor is not None and sk is not None
    has_parent = bool(has and sk.parents[joint] >= 0)
    if imgui.menu_item_simple("Add child joint", enabled=has):
        document.add_child(joint)
    if imgui.menu_item_simple("Insert joint in bone", enabled=has_parent):
        document.insert_in_bone(joint)
    if imgui.menu_item_simple("Snap to cross-section", enabled=has):
        document.snap_to_section(joint)
    mirror = document.mirror_of(joint) if has else None
    if imgui.menu_item_simple("Select mirror", enabled=mirror is not None):
        document.select(mirror)
    if imgui.menu_item_simple("Delete joint", "Del", enabled=has_parent):
        document.delete_joint(joint)
    imgui.separator()
    _, settings.mirror_edits = imgui.menu_item("Mirror edits", "", settings.mirror_edits)
    imgui.end_menu()


def file_panel(opener: "FileOpener", document: "DocumentState", rig_busy: bool) -> None:
    """Typed-path open (works everywhere, headless too), native browse where available, load
    progress; the open file's rig. rig_busy: a rig is being predicted or a clip baked."""
    if opener.focus_path_input:
        imgui.set_keyboard_focus_here()
        opener.focus_path_input = False
    imgui.set_next_item_width(-imgui.calc_text_size("Path").x - imgui.get_style().item_inner_spacing.x)
    entered, opener.typed_path = imgui.input_text("Path", opener.typed_path, imgui.InputTextFlags_.enter_returns_true)
    typed = opener.typed_path.strip()
    can_open = bool(typed) and not opener.busy
    imgui.begin_disabled(not can_open)
    if (imgui.button("Open") or entered) and can_open:
        opener.open(typed)
    imgui.end_disabled()
    if opener.dialogs.available:
        imgui.same_line()
        imgui.begin_disabled(opener.busy)
        if imgui.button("Browse..."):
            opener.browse()
        imgui.end_disabled()
    if opener.busy:
        imgui.progress_bar(-imgui.get_time(), (-1.0, 0.0), f"Loading {opener.loading.name}...")
    doc = document.state.document
    imgui.separator()
    if doc is None:
        imgui.text_disabled("No file open (type a path, drop a file, or File > Open)")
        return
    imgui.text(doc.source.name)
    imgui.set_item_tooltip(str(doc.source))
    imgui.text(f"{len(doc.gaussians):,} splats, SH degree {doc.gaussians.sh_degree}")
    rig_row(document, rig_busy)


def _path_row(label: str, value: str, button: str, enabled: bool) -> tuple[str, bool]:
    """A typed path with a button under it; returns (text, whether the button or Enter fired)."""
    imgui.set_next_item_width(-imgui.calc_text_size(label).x - imgui.get_style().item_inner_spacing.x)
    entered, value = imgui.input_text(label, value, imgui.InputTextFlags_.enter_returns_true)
    ok = enabled and bool(value.strip())
    imgui.begin_disabled(not ok)
    fired = (imgui.button(button) or entered) and ok
    imgui.end_disabled()
    return value, fired


def rig_row(document: "DocumentState", busy: bool) -> None:
    """Typed rig path + "Load rig" (not while `busy`), and what the loaded rig holds."""
    imgui.separator_text("Rig")
    document.typed_rig, fired = _path_row("Rig", document.typed_rig, "Load rig", not busy)
    if fired:
        document.load_rig(document.typed_rig.strip())
    state = document.state
    rig = state.rig
    if rig is None:
        imgui.text_disabled("No rig (NAME.rig.json skinning these splats, or Rig > Predict)")
    elif state.rig_path is None:
        imgui.text(f"Predicted rig (not saved): {len(rig.skeleton)} joints")
    else:
        imgui.text(f"{state.rig_path.name}: {len(rig.skeleton)} joints")
        imgui.set_item_tooltip(str(state.rig_path))


def _label_width(label: str) -> float:
    return -imgui.calc_text_size(label).x - imgui.get_style().item_inner_spacing.x


def rig_panel(job: "RigPrediction", document: "DocumentState", settings: "ViewSettings",
              dialogs: "NativeDialogs") -> None:
    """Predict a rig for the shown splats (sampling steps, seed, predictor, Predict / Re-sample /
    Cancel, progress, per-stage times, warnings), steer its secondary joints (density,
    re-sampling a group), show or hide the skeleton overlay, save the rig."""
    state = document.state
    busy = job.busy
    imgui.begin_disabled(state.document is None)
    imgui.separator_text("Predict")
    imgui.begin_disabled(busy)
    imgui.set_next_item_width(_label_width("Sampling steps"))
    _, job.steps = imgui.slider_int("Sampling steps", job.steps, *STEPS_RANGE, "auto" if job.steps == 0 else "%d",
                                    flags=imgui.SliderFlags_.always_clamp)
    imgui.set_item_tooltip("Denoising steps of the diffusion models (auto: 4 for the body and for hair and cloth, "
                           "chosen on the validation split)")
    imgui.set_next_item_width(_label_width("Sampling steps"))
    _, seed = imgui.input_int("Seed", job.seed)
    job.seed = max(0, seed)
    imgui.set_next_item_width(_label_width("Sampling steps"))
    if imgui.begin_combo("Predictor", PREDICTOR_LABELS[job.predictor]):
        for name in PREDICTORS:
            if imgui.selectable(PREDICTOR_LABELS[name], name == job.predictor)[0]:
                job.predictor = name
        imgui.end_combo()
    imgui.set_item_tooltip("What predicts the hair and cloth joints: GSDiff (48 diffusion samples and their "
                           "consensus) or the regression baseline (one pass); or, for an animal, a fish or "
                           "another character that is not humanoid, Shape: every joint along the shape, "
                           "no models, weights by distance")
    if imgui.button("Predict"):
        job.predict()
    imgui.set_item_tooltip("Rig the splats as shown (orientation included)")
    imgui.same_line()
    if imgui.button("Re-sample"):
        job.resample()
    imgui.set_item_tooltip("Next seed, then predict: the diffusion models propose another skeleton")
    imgui.end_disabled()
    imgui.same_line()
    imgui.begin_disabled(not busy or job.cancelling)
    if imgui.button("Cancel"):
        job.cancel()
    imgui.end_disabled()
    if busy:
        stage, fraction = job.progress
        if job.cancelling:
            text = "cancelling..."
        elif stage == LOADING_STAGE:
            text = f"{LOADING_STAGE}..."
        else:
            text = f"{stage}... {fraction:.0%}"
        imgui.progress_bar(fraction if fraction > 0 else -imgui.get_time(), (-1.0, 0.0), text)
    info = state.rig_info
    if info is not None and state.rig is not None:
        _rig_report(info)
    _secondary_joints(job, document)
    imgui.separator_text("Display")
    _, settings.show_skeleton = imgui.checkbox("Show skeleton", settings.show_skeleton)
    imgui.same_line()
    imgui.begin_disabled(not settings.show_skeleton)
    _, settings.xray = imgui.checkbox("X-ray", settings.xray)
    imgui.set_item_tooltip("On: the whole skeleton. Off: hide joints and bones behind the splats")
    imgui.end_disabled()
    _, settings.show_weights = imgui.checkbox("Weights", settings.show_weights)
    imgui.set_item_tooltip("Colour the splats by the selected joint's skinning weight (blue 0 ... red 1)")
    imgui.same_line()
    _, settings.show_points = imgui.checkbox("Splat centres", settings.show_points)
    imgui.set_item_tooltip("Show each splat as a dot at its centre")
    imgui.separator_text("Save")
    style = imgui.get_style()
    buttons = [b for b in ("Save rig", "Save as..." if dialogs.available else None) if b]
    width = sum(imgui.calc_text_size(b).x + 2 * style.frame_padding.x + style.item_spacing.x for b in buttons)
    imgui.set_next_item_width(-width)
    _, document.typed_save = imgui.input_text_with_hint(SAVE_FIELD, "NAME.rig.json", document.typed_save)
    imgui.set_item_tooltip("Writes NAME.rig.json and NAME.rig.npz (the skin) beside it")
    can_save = state.rig is not None and bool(document.typed_save.strip())
    imgui.same_line()
    imgui.begin_disabled(not can_save)
    if imgui.button("Save rig"):
        document.save_rig(document.typed_save.strip())
    imgui.end_disabled()
    if dialogs.available:
        imgui.same_line()
        imgui.begin_disabled(state.rig is None)
        if imgui.button("Save as..."):
            dialogs.save_rig(document.typed_save.strip())
        imgui.end_disabled()
    imgui.end_disabled()


def _secondary_joints(job: "RigPrediction", document: "DocumentState") -> None:
    """The density sliders (one for every group, one per group under "Per group") re-decoding the
    rig's secondary samples, and Re-sample hair / cloth / the selected joint's group."""
    imgui.separator_text("Secondary joints")
    source = job.density_source()
    regression = source is not None and source.info.predictor == "regression"
    info = document.state.rig_info
    shape = info is not None and info.predictor == "shape"
    imgui.begin_disabled(source is None or regression)
    _density_slider(job, "Density", None)
    if regression:
        why = "The regression baseline's joints all have p = 1: density does not change them"
    elif shape:
        why = "The shape skeleton is built whole from the shape: it has no samples to re-decode"
    elif source is None:
        why = "Predict a rig first: only a rig predicted here has the samples to re-decode"
    else:
        why = ("Fewer (left) or more (right) hair and cloth joints from the same samples, without the model; "
               "0.5: the expected-IoU choice. Joints edited by hand stay")
    imgui.set_item_tooltip(why)
    if imgui.tree_node("Per group"):
        for group in GROUP_SLIDERS:
            _density_slider(job, group.capitalize(), group)
            imgui.set_item_tooltip(why)
        imgui.tree_pop()
    imgui.end_disabled()
    sk = document.skeleton()
    if sk is not None:
        counts = ", ".join(f"{sum(g == group for g in sk.groups)} {group}" for group in DENSITY_GROUPS)
        imgui.text_disabled(counts + (f"; re-decoded in {job.redecode_ms:.0f} ms" if job.redecode_ms else ""))
    imgui.begin_disabled(job.busy or sk is None or job.predictor == "shape")  # shape rigs have no samples
    for i, group in enumerate(GROUP_SLIDERS):
        if i:
            imgui.same_line()
        if imgui.button(f"Re-sample {group}"):
            job.resample_group(group)
        imgui.set_item_tooltip(f"New {group} joints (next seed); every other joint stays exactly where it is")
    joint = document.selected_joint
    selected = sk.groups[joint] if sk is not None and joint is not None and joint < len(sk) else "body"
    imgui.begin_disabled(selected == "body")
    if imgui.button("Re-sample selected group"):
        job.resample_group(selected)
    imgui.set_item_tooltip("New joints for the selected joint's group (hair, cloth or accessory)")
    imgui.same_line()
    if imgui.button("Re-sample selected chain"):
        job.resample_chain(joint)
    imgui.set_item_tooltip("New joints where the selected joint and its descendants of its group are; every other "
                           "joint, of every group, stays exactly where it is")
    imgui.end_disabled()
    imgui.end_disabled()


def _density_slider(job: "RigPrediction", label: str, group: str | None) -> None:
    """One density slider: each change re-decodes; a whole drag is one undo step."""
    key = group or ""
    value = job.density.overall if group is None else job.density.of(group)
    imgui.set_next_item_width(_label_width("Sampling steps"))
    changed, value = imgui.slider_float(label, value, 0.0, 1.0, "%.2f", flags=imgui.SliderFlags_.always_clamp)
    if changed:
        job.set_density(value, group, merge=job.density_held == key)
        job.density_held = key
    if not imgui.is_item_active() and job.density_held == key:
        job.density_held = None


def _rig_report(info) -> None:
    """Seconds per stage of the last prediction (two stages a row), and its warnings."""
    total = sum(info.timings.values())
    imgui.text(f"Seed {info.seed}, {info.steps or 'auto'} steps: {total:.2f} s")
    if info.load_seconds > 0:
        imgui.same_line()
        imgui.text_disabled(f"+ {info.load_seconds:.1f} s to load")
        imgui.set_item_tooltip("The first prediction loads the models")
    flags = imgui.TableFlags_.sizing_stretch_prop | imgui.TableFlags_.borders_inner_v
    items = list(info.timings.items())
    if items and imgui.begin_table("rig-timings", 4, flags):
        for _ in range(2):
            imgui.table_setup_column("stage", imgui.TableColumnFlags_.width_stretch)
            imgui.table_setup_column("ms", imgui.TableColumnFlags_.width_fixed)
        for row in range(0, len(items), 2):
            imgui.table_next_row()
            for stage, seconds in items[row:row + 2]:
                imgui.table_next_column()
                imgui.text_disabled(stage)
                imgui.table_next_column()
                imgui.text(f"{seconds * 1000:5.0f} ms")
        imgui.end_table()
    for warning in info.warnings:
        imgui.push_style_color(imgui.Col_.text, WARNING_COLOR)
        imgui.text_wrapped(f"! {warning}")
        imgui.pop_style_color()


def motion_panel(motion: "MotionControl", files: "WorkFiles", dialogs: "NativeDialogs") -> None:
    """The timeline: the clip library (bundled clips and the user's BVH files, kept in the
    preferences) beside the transport (play/pause, frame scrub, loop, speed, reset to rest); one
    column under the other when the window is narrow. (In the wide layout the widgets sit in the
    table's id scope: tests find them as "//Motion/**/walk".)"""
    if motion.document.state.rig is None:
        imgui.text_disabled("Load a rig (File panel) to play motions")
        return
    wide = imgui.get_content_region_avail().x > TWO_COLUMNS_MIN_WIDTH
    if wide and imgui.begin_table("motion-columns", 2, imgui.TableFlags_.borders_inner_v
                                  | imgui.TableFlags_.sizing_stretch_prop):
        imgui.table_setup_column("clips", imgui.TableColumnFlags_.width_stretch, 0.42)
        imgui.table_setup_column("transport", imgui.TableColumnFlags_.width_stretch, 0.58)
        imgui.table_next_row()
        imgui.table_next_column()
        _clip_library(motion, files, dialogs)
        imgui.table_next_column()
        _transport(motion)
        imgui.end_table()
        return
    _clip_library(motion, files, dialogs)
    _transport(motion)


def _clip_library(motion: "MotionControl", files: "WorkFiles", dialogs: "NativeDialogs") -> None:
    """The clips, greyed out only while a picked clip is read and retargeted (while its springs
    are simulated another clip can be picked), and the simulation's progress."""
    busy = motion.loading
    imgui.separator_text("Clips")
    imgui.begin_disabled(busy)
    current = motion.current_clip()
    user = files.user_clips()
    for path in files.clip_library():
        if imgui.selectable(path.stem, current == path)[0]:
            motion.bake(path)
        imgui.set_item_tooltip(str(path))
        if path in user and imgui.begin_popup_context_item(f"##clip-menu-{path}"):
            if imgui.menu_item_simple("Remove from the library"):
                files.remove_clip(path)
            imgui.end_popup()
    imgui.end_disabled()
    motion.typed_bvh, fired = _path_row("Clip", motion.typed_bvh, "Bake", not busy)
    if fired:
        files.add_clip(motion.typed_bvh.strip())
        motion.bake(motion.typed_bvh.strip())
    imgui.set_item_tooltip("Add the typed .bvh or .vrma clip to the clip library and bake it (or drop motion files "
                           "on the window)")
    if dialogs.available:
        imgui.same_line()
        if imgui.button("Add..."):
            dialogs.add_clips()
    if busy:
        imgui.progress_bar(-imgui.get_time(), (-1.0, 0.0), f"baking {Path(motion.baking_label).name}...")
    elif motion.baking and motion.progress is not None:
        imgui.progress_bar(motion.progress, (-1.0, 0.0), f"simulating {motion.progress:.0%}")


def _transport(motion: "MotionControl") -> None:
    pb = motion.playback
    imgui.separator_text(pb.clip.path.stem if pb.clip is not None else "No clip")
    imgui.begin_disabled(pb.clip is None)
    imgui.begin_disabled(pb.playing)
    if imgui.button("Play"):
        pb.play()
    imgui.end_disabled()
    imgui.same_line()
    imgui.begin_disabled(not pb.playing)
    if imgui.button("Pause"):
        pb.pause()
    imgui.end_disabled()
    imgui.same_line()
    if imgui.button("Reset to rest"):
        motion.reset_pose()
    imgui.set_item_tooltip("Stop, show the rest pose, and drop the pose preview")
    imgui.same_line()
    _, pb.loop = imgui.checkbox("Loop", pb.loop)
    last = pb.clip.frames - 1 if pb.clip is not None else 0
    imgui.set_next_item_width(_label_width("Speed"))
    changed, frame = imgui.slider_int("Frame", pb.frame, 0, last)
    if changed:
        pb.seek(frame)
    imgui.set_next_item_width(_label_width("Speed"))
    changed, speed = imgui.slider_float("Speed", pb.speed, *SPEED_RANGE, "%.2fx")
    if changed:
        pb.set_speed(speed)
    if pb.at_rest:
        imgui.text_disabled("rest pose")
    else:
        imgui.text_disabled(f"frame {pb.frame} / {last}" + ("" if motion.preview.empty else ", pose preview"))
    imgui.end_disabled()


def view_panel(state: "AppState", viewport: "Viewport") -> None:
    """Camera framing and the document's orientation (quarter turns about the world axes)."""
    imgui.begin_disabled(state.document is None)
    if imgui.button("Frame (F)"):
        viewport.frame()
    imgui.separator_text("Orientation")
    for axis in AXES:
        imgui.align_text_to_frame_padding()
        imgui.text(axis)
        for degrees in (-90, 90):
            imgui.same_line()
            if imgui.button(f"{degrees:+d}##{axis}"):
                state.rotate(axis, degrees)
    if imgui.button("Reset orientation"):
        state.reset_orientation()
    doc = state.document
    if doc is not None:
        for row in doc.orientation[:3, :3]:
            imgui.text_disabled("  ".join(f"{v:+.2f}" for v in row))
    imgui.end_disabled()


def stats_panel(state: "AppState", vp: "Viewport") -> None:
    """Splat counts, frame rate and rolling-median stage timings; the sort-mode switch."""
    vp.stats_shown_frame = imgui.get_frame_count()
    io = imgui.get_io()
    doc = state.document
    imgui.text(f"Splats    {len(doc.gaussians) if doc else 0:,}")
    visible = vp.timings.last_visible
    imgui.text(f"Visible   {visible:,}" if visible >= 0 else "Visible   -")
    imgui.text(f"FPS       {io.framerate:.1f}  ({1000.0 / max(io.framerate, 1e-6):.1f} ms)")
    imgui.text(f"View      {vp.size[0]} x {vp.size[1]} px")
    imgui.separator_text(f"Render, median of {len(vp.timings)} frames")
    for label, field in (("Prepare", "prepare_ms"), ("Sort", "sort_ms"), ("Draw", "draw_ms"), ("Total", "total_ms")):
        imgui.text(f"{label:<9} {vp.timings.median(field):7.2f} ms" if len(vp.timings) else f"{label:<9}       - ms")
    imgui.separator_text("Depth sort")
    for label, mode in SORT_MODES:
        if imgui.radio_button(label, vp.sort_mode == mode):
            vp.sort_mode = mode
        imgui.same_line()
    imgui.new_line()


def status_bar(state: "AppState", opener: "FileOpener", prediction: "RigPrediction", exporter: "Exporter",
               reskin: "ReskinJob") -> None:
    """One line: the load, rig prediction or export in progress, or the last message; and
    whether the skin is being recomputed."""
    spinner = "|/-\\"[int(imgui.get_time() * 8) % 4]
    job = exporter.job
    if opener.busy:
        imgui.text(f"{spinner} Loading {opener.loading}...")
    elif prediction.busy:
        stage, fraction = prediction.progress
        imgui.text(f"{spinner} Rigging: {stage} ({fraction:.0%})")
    elif job.busy:
        imgui.text(f"{spinner} Exporting {Path(job.label).name}: {job.progress:.0%}")
    else:
        imgui.text(state.status)
    if reskin.busy:
        imgui.same_line()
        imgui.text_colored(WARNING_COLOR, f"  {spinner} re-skinning\u2026")


def error_popup(state: "AppState") -> None:
    """A modal with the last error (titled by its kind); the current document and rig stay behind it."""
    if state.error is not None and not imgui.is_popup_open(ERROR_POPUP):
        imgui.open_popup(ERROR_POPUP)
    title = state.error_title + ERROR_POPUP
    opened, _ = imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)
    if not opened:
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * 40)
    imgui.text_wrapped(state.error or "")
    imgui.pop_text_wrap_pos()
    if imgui.button("OK") or imgui.is_key_pressed(imgui.Key.escape):
        state.clear_error()
        imgui.close_current_popup()
    imgui.end_popup()

"""The side panels (File, View, Stats, Motion), the menu bar, the status bar and the error popup.

Each function draws inside the current imgui window and acts on a `Studio`
(app/studio.py); none touches GL directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from imgui_bundle import hello_imgui, imgui

from app.playback import SPEED_RANGE
from app.state import AXES

if TYPE_CHECKING:
    from app.studio import Studio

ERROR_POPUP = "Cannot open file"
SORT_MODES = (("GPU", "gpu"), ("CPU", "cpu"))


def main_menus(studio: "Studio") -> None:
    """The main menu bar: "File", then HelloImGui's "View" (window visibility, themes)."""
    if imgui.begin_menu("File"):
        if imgui.menu_item_simple("Open...", "Ctrl+O", enabled=not studio.loader.busy):
            studio.browse()
        if studio.demo_path is not None and imgui.menu_item_simple("Open demo", enabled=not studio.loader.busy):
            studio.open(studio.demo_path)
        imgui.separator()
        if imgui.menu_item_simple("Quit"):
            hello_imgui.get_runner_params().app_shall_exit = True
        imgui.end_menu()
    hello_imgui.show_view_menu(hello_imgui.get_runner_params())


def file_panel(studio: "Studio") -> None:
    """Typed-path open (works everywhere, headless too), native browse where available, load progress."""
    if studio.focus_path_input:
        imgui.set_keyboard_focus_here()
        studio.focus_path_input = False
    imgui.set_next_item_width(-imgui.calc_text_size("Path").x - imgui.get_style().item_inner_spacing.x)
    entered, studio.typed_path = imgui.input_text("Path", studio.typed_path, imgui.InputTextFlags_.enter_returns_true)
    typed = studio.typed_path.strip()
    can_open = bool(typed) and not studio.loader.busy
    imgui.begin_disabled(not can_open)
    if (imgui.button("Open") or entered) and can_open:
        studio.open(typed)
    imgui.end_disabled()
    if studio.native_dialog:
        imgui.same_line()
        imgui.begin_disabled(studio.loader.busy)
        if imgui.button("Browse..."):
            studio.browse()
        imgui.end_disabled()
    if studio.loader.busy:
        imgui.progress_bar(-imgui.get_time(), (-1.0, 0.0), f"Loading {studio.loader.path.name}...")
    doc = studio.state.document
    imgui.separator()
    if doc is None:
        imgui.text_disabled("No file open (type a path, drop a file, or File > Open)")
        return
    imgui.text(doc.source.name)
    imgui.set_item_tooltip(str(doc.source))
    imgui.text(f"{len(doc.gaussians):,} splats, SH degree {doc.gaussians.sh_degree}")
    rig_row(studio)


def _path_row(label: str, value: str, button: str, enabled: bool) -> tuple[str, bool]:
    """A typed path with a button under it; returns (text, whether the button or Enter fired)."""
    imgui.set_next_item_width(-imgui.calc_text_size(label).x - imgui.get_style().item_inner_spacing.x)
    entered, value = imgui.input_text(label, value, imgui.InputTextFlags_.enter_returns_true)
    ok = enabled and bool(value.strip())
    imgui.begin_disabled(not ok)
    fired = (imgui.button(button) or entered) and ok
    imgui.end_disabled()
    return value, fired


def rig_row(studio: "Studio") -> None:
    """Typed rig path + "Load rig", and what the loaded rig holds."""
    imgui.separator_text("Rig")
    studio.typed_rig, fired = _path_row("Rig", studio.typed_rig, "Load rig", not studio.baker.busy)
    if fired:
        studio.load_rig(studio.typed_rig.strip())
    rig = studio.state.rig
    if rig is None:
        imgui.text_disabled("No rig (NAME.rig.json skinning these splats)")
    else:
        imgui.text(f"{studio.state.rig_path.name}: {len(rig.skeleton)} joints")
        imgui.set_item_tooltip(str(studio.state.rig_path))


def motion_panel(studio: "Studio") -> None:
    """Clip list (bundled + typed BVH), play/pause, frame scrub, loop, speed, reset to rest."""
    if studio.state.rig is None:
        imgui.text_disabled("Load a rig (File panel) to play motions")
        return
    pb = studio.playback
    busy = studio.baker.busy
    imgui.separator_text("Clips")
    imgui.begin_disabled(busy)
    current = pb.clip.path if pb.clip is not None else None
    for path in studio.clips:
        if imgui.selectable(path.stem, current == path)[0]:
            studio.bake(path)
    imgui.end_disabled()
    studio.typed_bvh, fired = _path_row("BVH", studio.typed_bvh, "Bake", not busy)
    if fired:
        studio.bake(studio.typed_bvh.strip())
    if busy:
        imgui.progress_bar(-imgui.get_time(), (-1.0, 0.0), f"baking {Path(studio.baker.label).name}...")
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
        pb.reset()
    last = pb.clip.frames - 1 if pb.clip is not None else 0
    imgui.set_next_item_width(-imgui.calc_text_size("Speed").x - imgui.get_style().item_inner_spacing.x)
    changed, frame = imgui.slider_int("Frame", pb.frame, 0, last)
    if changed:
        pb.seek(frame)
    _, pb.loop = imgui.checkbox("Loop", pb.loop)
    imgui.set_next_item_width(-imgui.calc_text_size("Speed").x - imgui.get_style().item_inner_spacing.x)
    changed, speed = imgui.slider_float("Speed", pb.speed, *SPEED_RANGE, "%.2fx")
    if changed:
        pb.set_speed(speed)
    imgui.text_disabled("rest pose" if pb.at_rest else f"frame {pb.frame} / {last}")
    imgui.end_disabled()


def view_panel(studio: "Studio") -> None:
    """Camera framing and the document's orientation (quarter turns about the world axes)."""
    imgui.begin_disabled(studio.state.document is None)
    if imgui.button("Frame (F)"):
        studio.viewport.frame()
    imgui.separator_text("Orientation")
    for axis in AXES:
        imgui.align_text_to_frame_padding()
        imgui.text(axis)
        for degrees in (-90, 90):
            imgui.same_line()
            if imgui.button(f"{degrees:+d}##{axis}"):
                studio.state.rotate(axis, degrees)
    if imgui.button("Reset orientation"):
        studio.state.reset_orientation()
    doc = studio.state.document
    if doc is not None:
        for row in doc.orientation[:3, :3]:
            imgui.text_disabled("  ".join(f"{v:+.2f}" for v in row))
    imgui.end_disabled()


def stats_panel(studio: "Studio") -> None:
    """Splat counts, frame rate and rolling-median stage timings; the sort-mode switch."""
    studio.stats_drawn_frame = imgui.get_frame_count()
    vp = studio.viewport
    io = imgui.get_io()
    doc = studio.state.document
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


def status_bar(studio: "Studio") -> None:
    """One line: the load in progress, or the last message."""
    if studio.loader.busy:
        spinner = "|/-\\"[int(imgui.get_time() * 8) % 4]
        imgui.text(f"{spinner} Loading {studio.loader.path}...")
    else:
        imgui.text(studio.state.status)


def error_popup(studio: "Studio") -> None:
    """A modal with the last load error; the current document stays open behind it."""
    if studio.state.error is not None and not imgui.is_popup_open(ERROR_POPUP):
        imgui.open_popup(ERROR_POPUP)
    opened, _ = imgui.begin_popup_modal(ERROR_POPUP, None, imgui.WindowFlags_.always_auto_resize)
    if not opened:
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * 40)
    imgui.text_wrapped(studio.state.error or "")
    imgui.pop_text_wrap_pos()
    if imgui.button("OK") or imgui.is_key_pressed(imgui.Key.escape):
        studio.state.clear_error()
        imgui.close_current_popup()
    imgui.end_popup()

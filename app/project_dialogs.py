"""Modals about projects: recover unsaved work found at start, locate a project's moved source
file, and typed-path "Open project" / "Save project as" (where no native file dialog exists).

Each function is drawn every frame from Studio.show_gui and opens its popup when the work files
ask (a field set on `WorkFiles`, app/work_files.py), which also do the work.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imgui_bundle import imgui

if TYPE_CHECKING:
    from app.native_dialogs import NativeDialogs
    from app.work_files import WorkFiles

RECOVERY_POPUP = "Recover unsaved work?###drive-recovery"
LOCATE_POPUP = "Source file not found###drive-locate"
PROJECT_PATH_POPUP = "###drive-project-path"
PROJECT_PATH_FIELD = "##project-path"
LOCATE_FIELD = "##source-path"
_WRAP_EM = 36


def _modal(name: str, wanted: bool) -> bool:
    if wanted and not imgui.is_popup_open(name):
        imgui.open_popup(name)
    opened, _ = imgui.begin_popup_modal(name, None, imgui.WindowFlags_.always_auto_resize)
    return opened


def recovery_modal(files: "WorkFiles") -> None:
    """Offer the recovery copy `files.recovery_offer` (a path) left by a session that did not end cleanly."""
    if not _modal(RECOVERY_POPUP, files.recovery_offer is not None):
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * _WRAP_EM)
    imgui.text_wrapped("The last session ended with unsaved work. Recover it?")
    if files.recovery_offer is not None:
        imgui.text_disabled(str(files.recovery_offer))
    imgui.pop_text_wrap_pos()
    if imgui.button("Recover"):
        files.recover()
        imgui.close_current_popup()
    imgui.same_line()
    if imgui.button("Discard") or imgui.is_key_pressed(imgui.Key.escape):
        files.discard_recovery()
        imgui.close_current_popup()
    imgui.end_popup()


def locate_source_modal(files: "WorkFiles", dialogs: "NativeDialogs") -> None:
    """A project (`files.pending_project`) whose source file moved: type or browse for it."""
    project = files.pending_project
    if not _modal(LOCATE_POPUP, project is not None):
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * _WRAP_EM)
    if project is not None:
        imgui.text_wrapped(f"The project's source file {project.source.path} is missing. Where is it now?")
    imgui.pop_text_wrap_pos()
    if files.locate_error:
        imgui.text_colored((1.0, 0.45, 0.4, 1.0), files.locate_error)
    imgui.set_next_item_width(imgui.get_font_size() * 28)
    entered, files.typed_source = imgui.input_text(LOCATE_FIELD, files.typed_source,
                                                    imgui.InputTextFlags_.enter_returns_true)
    if dialogs.available:
        imgui.same_line()
        if imgui.button("Browse...##source"):
            dialogs.locate_source()
    if imgui.button("Use this file") or entered:
        if files.locate_source(files.typed_source.strip()):
            imgui.close_current_popup()
    imgui.same_line()
    if imgui.button("Cancel##locate") or files.pending_project is None:
        files.pending_project = None
        imgui.close_current_popup()
    imgui.end_popup()


def project_path_modal(files: "WorkFiles") -> None:
    """Typed path for "Open project..." or "Save project as..." (`files.project_path_action`)."""
    action = files.project_path_action
    title = {"open": "Open project", "save": "Save project as"}.get(action, "Project")
    name = title + PROJECT_PATH_POPUP
    if action is not None and not imgui.is_popup_open(name):
        imgui.open_popup(name)
        files.focus_project_path = True
    opened, _ = imgui.begin_popup_modal(name, None, imgui.WindowFlags_.always_auto_resize)
    if not opened:
        return
    if files.focus_project_path:
        imgui.set_keyboard_focus_here()
        files.focus_project_path = False
    imgui.set_next_item_width(imgui.get_font_size() * 28)
    entered, files.typed_project = imgui.input_text_with_hint(PROJECT_PATH_FIELD, "NAME.drive", files.typed_project,
                                                              imgui.InputTextFlags_.enter_returns_true)
    label = "Open" if action == "open" else "Save"
    if (imgui.button(f"{label}##project") or entered) and files.typed_project.strip():
        path = files.typed_project.strip()
        files.project_path_action = None
        imgui.close_current_popup()
        if action == "open":
            files.open_project(path)
        else:
            files.save_project(path)
    imgui.same_line()
    if imgui.button("Cancel##project") or imgui.is_key_pressed(imgui.Key.escape):
        files.project_path_action = None
        imgui.close_current_popup()
    imgui.end_popup()

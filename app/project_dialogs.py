"""Modals about projects: recover unsaved work found at start, locate a project's moved source
file, and typed-path "Open project" / "Save project as" (where no native file dialog exists).

Each function is drawn every frame from Studio.show_gui and opens its popup when the studio asks
(a field set on the studio); the studio does the work (app/studio.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imgui_bundle import imgui

if TYPE_CHECKING:
    from app.studio import Studio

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


def recovery_modal(studio: "Studio") -> None:
    """Offer the recovery copy `studio.files.recovery_offer` (a path) left by a session that did not end cleanly."""
    if not _modal(RECOVERY_POPUP, studio.files.recovery_offer is not None):
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * _WRAP_EM)
    imgui.text_wrapped("The last session ended with unsaved work. Recover it?")
    if studio.files.recovery_offer is not None:
        imgui.text_disabled(str(studio.files.recovery_offer))
    imgui.pop_text_wrap_pos()
    if imgui.button("Recover"):
        studio.files.recover()
        imgui.close_current_popup()
    imgui.same_line()
    if imgui.button("Discard") or imgui.is_key_pressed(imgui.Key.escape):
        studio.files.discard_recovery()
        imgui.close_current_popup()
    imgui.end_popup()


def locate_source_modal(studio: "Studio") -> None:
    """A project (`studio.files.pending_project`) whose source file moved: type or browse for it."""
    project = studio.files.pending_project
    if not _modal(LOCATE_POPUP, project is not None):
        return
    imgui.push_text_wrap_pos(imgui.get_font_size() * _WRAP_EM)
    if project is not None:
        imgui.text_wrapped(f"The project's source file {project.source.path} is missing. Where is it now?")
    imgui.pop_text_wrap_pos()
    if studio.files.locate_error:
        imgui.text_colored((1.0, 0.45, 0.4, 1.0), studio.files.locate_error)
    imgui.set_next_item_width(imgui.get_font_size() * 28)
    entered, studio.files.typed_source = imgui.input_text(LOCATE_FIELD, studio.files.typed_source,
                                                    imgui.InputTextFlags_.enter_returns_true)
    if studio.native_dialog:
        imgui.same_line()
        if imgui.button("Browse...##source"):
            studio.browse_source()
    if imgui.button("Use this file") or entered:
        if studio.files.locate_source(studio.files.typed_source.strip()):
            imgui.close_current_popup()
    imgui.same_line()
    if imgui.button("Cancel##locate") or studio.files.pending_project is None:
        studio.files.pending_project = None
        imgui.close_current_popup()
    imgui.end_popup()


def project_path_modal(studio: "Studio") -> None:
    """Typed path for "Open project..." or "Save project as..." (`studio.files.project_path_action`)."""
    action = studio.files.project_path_action
    title = {"open": "Open project", "save": "Save project as"}.get(action, "Project")
    name = title + PROJECT_PATH_POPUP
    if action is not None and not imgui.is_popup_open(name):
        imgui.open_popup(name)
        studio.files.focus_project_path = True
    opened, _ = imgui.begin_popup_modal(name, None, imgui.WindowFlags_.always_auto_resize)
    if not opened:
        return
    if studio.files.focus_project_path:
        imgui.set_keyboard_focus_here()
        studio.files.focus_project_path = False
    imgui.set_next_item_width(imgui.get_font_size() * 28)
    files = studio.files
    entered, files.typed_project = imgui.input_text_with_hint(PROJECT_PATH_FIELD, "NAME.drive", files.typed_project,
                                                              imgui.InputTextFlags_.enter_returns_true)
    label = "Open" if action == "open" else "Save"
    if (imgui.button(f"{label}##project") or entered) and studio.files.typed_project.strip():
        path = studio.files.typed_project.strip()
        studio.files.project_path_action = None
        imgui.close_current_popup()
        if action == "open":
            studio.files.open_project(path)
        else:
            studio.files.save_project(path)
    imgui.same_line()
    if imgui.button("Cancel##project") or imgui.is_key_pressed(imgui.Key.escape):
        studio.files.project_path_action = None
        imgui.close_current_popup()
    imgui.end_popup()

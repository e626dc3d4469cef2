"""The "Viewport" dockable window: the rendered splats, the skeleton overlay with the selected
joint, the joint gizmo, and picking by click.

Order inside the window (see app/gizmo.py for why): the gizmo is processed first, drawing into
the upper of two draw-list channels, then the view's image and mouse button (inert while the
gizmo is hovered or dragged) and the skeleton go to the lower channel; a click that did not drag
picks the nearest joint (app/picking.py) among those drawn.

Gizmo modes: at rest it moves the selected joint (a drag is one undo step through the editor's
begin_drag / drag_to / end_drag, mirrored when "Mirror edits" is on); with a clip shown and
paused it turns the joint for a pose preview (app/pose_preview.py); while playing there is none.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui

from app import gizmo as joint_gizmo
from app.picking import pick_joint

if TYPE_CHECKING:
    from app.document_state import DocumentState
    from app.file_opener import FileOpener
    from app.gizmo import JointGizmo
    from app.motion_control import MotionControl
    from app.view_settings import ViewSettings
    from app.viewport import Viewport

EDIT_ERROR = "Cannot move the joint"


def _translation(p: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def gizmo_target(vp: "Viewport", document: "DocumentState", motion: "MotionControl",
                 settings: "ViewSettings") -> tuple[str, np.ndarray] | None:
    """(operation, (4, 4) studio-frame matrix of the selected joint) for the gizmo, or None."""
    joint, skeleton = document.selected_joint, document.overlay_skeleton()
    if joint is None or skeleton is None or document.state.editor is None or not vp.has_splats \
            or not 0 <= joint < len(skeleton) or not settings.show_skeleton:
        return None
    base = motion.base_matrices
    if base is None:  # rest pose: move the joint
        return joint_gizmo.TRANSLATE, _translation(skeleton.positions[joint].astype(np.float64))
    if motion.playback.playing or len(base) != len(skeleton):
        return None
    g = motion.preview.globals(base, skeleton.positions, skeleton.parents)
    return joint_gizmo.ROTATE, g[joint]


def _apply_gizmo(g: "JointGizmo", document: "DocumentState", motion: "MotionControl", settings: "ViewSettings",
                 operation: str, matrix: np.ndarray) -> None:
    """Hand this frame's gizmo drag to the editor (translate) or the pose preview (rotate)."""
    state, joint = document.state, document.selected_joint
    if operation == joint_gizmo.ROTATE:
        if g.moved:
            sk = document.overlay_skeleton()
            motion.preview.set_global(joint, matrix, motion.base_matrices, sk.positions, sk.parents)
        return
    editor = state.editor
    if g.started and not editor.dragging:
        document.edit("begin_drag", joint, mirror=settings.mirror_edits, title=EDIT_ERROR)
    if g.moved and editor.dragging:
        document.edit("drag_to", state.to_file(matrix[:3, 3]), title=EDIT_ERROR)
    if g.finished and editor.dragging:
        document.edit("end_drag", title=EDIT_ERROR)


def show_viewport(vp: "Viewport", document: "DocumentState", motion: "MotionControl", settings: "ViewSettings",
                  gizmo: "JointGizmo", opener: "FileOpener") -> None:
    """The window (begin/end are ours so the image fills it edge to edge)."""
    joint_gizmo.begin_frame()
    imgui.push_style_var(imgui.StyleVar_.window_padding, (0.0, 0.0))
    flags = imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse | imgui.WindowFlags_.no_background
    visible = imgui.begin("Viewport", None, flags)[0]
    imgui.pop_style_var()
    if visible:
        _draw(vp, document, motion, settings, gizmo, opener)
    imgui.end()


def _draw(vp: "Viewport", document: "DocumentState", motion: "MotionControl", settings: "ViewSettings",
          gizmo: "JointGizmo", opener: "FileOpener") -> None:
    origin, avail = imgui.get_cursor_screen_pos(), imgui.get_content_region_avail()
    w, h = max(avail.x, 1.0), max(avail.y, 1.0)
    dl = imgui.get_window_draw_list()
    dl.channels_split(2)
    dl.channels_set_current(1)
    target = gizmo_target(vp, document, motion, settings)
    if target is not None:
        operation, matrix = target
        cam = vp.controller.camera(max(1, round(w)), max(1, round(h)))
        moved = gizmo.manipulate(cam, (origin.x, origin.y), (w, h), matrix, operation)
        _apply_gizmo(gizmo, document, motion, settings, operation, moved)
    elif gizmo.active:
        if document.state.editor is not None and document.state.editor.dragging:
            document.edit("end_drag", title=EDIT_ERROR)
        gizmo.reset()
    dl.channels_set_current(0)
    measure = vp.stats_shown_frame >= imgui.get_frame_count() - 1
    vp.draw(measure, interactive=target is None or not gizmo.hovered())
    skeleton = document.overlay_skeleton() if settings.show_skeleton else None
    if skeleton is not None and vp.has_splats:
        vp.draw_skeleton(skeleton.positions, skeleton.parents, skeleton.groups, settings.xray, document.selected_joint)
        if vp.clicked is not None:
            _pick(vp, document, skeleton, vp.clicked)
    dl.channels_merge()
    if imgui.is_window_hovered() and not imgui.get_io().want_text_input and imgui.is_key_pressed(imgui.Key.f):
        vp.frame()
    corner = (origin.x + 8.0, origin.y + 8.0)  # the image's top-left corner (below the tab bar)
    if opener.busy:
        imgui.set_cursor_screen_pos(corner)
        imgui.text(f"Loading {opener.loading.name}...")
    elif target is not None:
        imgui.set_cursor_screen_pos(corner)
        imgui.text_disabled(_mode_text(document, settings, target[0]))


def _pick(vp: "Viewport", document: "DocumentState", skeleton, clicked: tuple[float, float]) -> None:
    (_, _), (w, h) = vp.image_rect
    cam = vp.controller.camera(max(1, round(w)), max(1, round(h)))
    positions = vp.overlay_positions if vp.overlay_positions is not None and len(vp.overlay_positions) == len(
        skeleton) else skeleton.positions
    document.select(pick_joint(clicked, positions, cam.projection() @ cam.view, (max(1, round(w)), max(1, round(h)))))


def _mode_text(document: "DocumentState", settings: "ViewSettings", operation: str) -> str:
    """What a drag of the gizmo does now."""
    name = document.overlay_skeleton().names[document.selected_joint]
    if operation == joint_gizmo.TRANSLATE:
        return f"Move {name}" + (" (mirrored)" if settings.mirror_edits else "")
    return f"Pose preview: turn {name} (Reset to rest clears it)"

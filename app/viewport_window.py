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
    from app.studio import Studio

EDIT_ERROR = "Cannot move the joint"


def _translation(p: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def gizmo_target(studio: "Studio") -> tuple[str, np.ndarray] | None:
    """(operation, (4, 4) studio-frame matrix of the selected joint) for the gizmo, or None."""
    joint, skeleton = studio.selected_joint, studio.overlay_skeleton()
    vp = studio.viewport
    if joint is None or skeleton is None or studio.state.editor is None or not vp.has_splats \
            or not 0 <= joint < len(skeleton) or not studio.show_skeleton:
        return None
    base = studio.base_matrices
    if base is None:  # rest pose: move the joint
        return joint_gizmo.TRANSLATE, _translation(skeleton.positions[joint].astype(np.float64))
    if studio.playback.playing or len(base) != len(skeleton):
        return None
    g = studio.preview.globals(base, skeleton.positions, skeleton.parents)
    return joint_gizmo.ROTATE, g[joint]


def _apply_gizmo(studio: "Studio", operation: str, matrix: np.ndarray) -> None:
    """Hand this frame's gizmo drag to the editor (translate) or the pose preview (rotate)."""
    g, state, joint = studio.gizmo, studio.state, studio.selected_joint
    if operation == joint_gizmo.ROTATE:
        if g.moved:
            sk = studio.overlay_skeleton()
            studio.preview.set_global(joint, matrix, studio.base_matrices, sk.positions, sk.parents)
        return
    editor = state.editor
    if g.started and not editor.dragging:
        studio.edit("begin_drag", joint, mirror=studio.mirror_edits, title=EDIT_ERROR)
    if g.moved and editor.dragging:
        studio.edit("drag_to", state.to_file(matrix[:3, 3]), title=EDIT_ERROR)
    if g.finished and editor.dragging:
        studio.edit("end_drag", title=EDIT_ERROR)


def show_viewport(studio: "Studio") -> None:
    """The window (begin/end are ours so the image fills it edge to edge)."""
    joint_gizmo.begin_frame()
    imgui.push_style_var(imgui.StyleVar_.window_padding, (0.0, 0.0))
    flags = imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
    visible = imgui.begin("Viewport", None, flags)[0]
    imgui.pop_style_var()
    if visible:
        _draw(studio)
    imgui.end()


def _draw(studio: "Studio") -> None:
    vp = studio.viewport
    origin, avail = imgui.get_cursor_screen_pos(), imgui.get_content_region_avail()
    w, h = max(avail.x, 1.0), max(avail.y, 1.0)
    dl = imgui.get_window_draw_list()
    dl.channels_split(2)
    dl.channels_set_current(1)
    target = gizmo_target(studio)
    if target is not None:
        operation, matrix = target
        cam = vp.controller.camera(max(1, round(w)), max(1, round(h)))
        moved = studio.gizmo.manipulate(cam, (origin.x, origin.y), (w, h), matrix, operation)
        _apply_gizmo(studio, operation, moved)
    elif studio.gizmo.active:
        if studio.state.editor is not None and studio.state.editor.dragging:
            studio.edit("end_drag", title=EDIT_ERROR)
        studio.gizmo.reset()
    dl.channels_set_current(0)
    measure = studio.stats_drawn_frame >= imgui.get_frame_count() - 1
    vp.draw(measure, interactive=target is None or not studio.gizmo.hovered())
    skeleton = studio.overlay_skeleton() if studio.show_skeleton else None
    if skeleton is not None and vp.has_splats:
        vp.draw_skeleton(skeleton.positions, skeleton.parents, skeleton.groups, studio.xray, studio.selected_joint)
        if vp.clicked is not None:
            _pick(studio, skeleton, vp.clicked)
    dl.channels_merge()
    if imgui.is_window_hovered() and not imgui.get_io().want_text_input and imgui.is_key_pressed(imgui.Key.f):
        vp.frame()
    corner = (origin.x + 8.0, origin.y + 8.0)  # the image's top-left corner (below the tab bar)
    if studio.loader.busy:
        imgui.set_cursor_screen_pos(corner)
        imgui.text(f"Loading {studio.loader.path.name}...")
    elif target is not None:
        imgui.set_cursor_screen_pos(corner)
        imgui.text_disabled(_mode_text(studio, target[0]))


def _pick(studio: "Studio", skeleton, clicked: tuple[float, float]) -> None:
    vp = studio.viewport
    (_, _), (w, h) = vp.image_rect
    cam = vp.controller.camera(max(1, round(w)), max(1, round(h)))
    positions = vp.overlay_positions if vp.overlay_positions is not None and len(vp.overlay_positions) == len(
        skeleton) else skeleton.positions
    studio.select(pick_joint(clicked, positions, cam.projection() @ cam.view, (max(1, round(w)), max(1, round(h)))))


def _mode_text(studio: "Studio", operation: str) -> str:
    """What a drag of the gizmo does now."""
    name = studio.overlay_skeleton().names[studio.selected_joint]
    if operation == joint_gizmo.TRANSLATE:
        return f"Move {name}" + (" (mirrored)" if studio.mirror_edits else "")
    return f"Pose preview: turn {name} (Reset to rest clears it)"

"""The Inspector window: the selected joint's name, group, position and parent, and the spring
parameters of the chain it belongs to.

Position is shown in the studio's frame (as the viewport shows it: the document's orientation
applied) and converted back to the rig's (file) frame for the editor. A drag of the position
field is one undo step: `begin_drag` when the field activates, `drag_to` while it changes,
`end_drag` when it is released after an edit (`cancel_drag` when nothing changed). Typing a value
(Ctrl+click) goes the same way. Spring parameters are applied when a slider is released, so one
slider drag is one undo step too.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from imgui_bundle import imgui

from drive_core.skeleton import GROUPS

if TYPE_CHECKING:
    from app.document_state import DocumentState
    from app.view_settings import ViewSettings

POSITION_FIELD = "Position"
MOVE_ERROR = "Cannot move the joint"
POSITION_SPEED = 0.002  # metres per pixel dragged
SPRING_FIELDS = (  # (SpringParams field, label, min, max, format)
    ("stiffness", "Stiffness", 0.0, 4.0, "%.2f"),
    ("drag", "Drag", 0.0, 1.0, "%.2f"),
    ("gravity_power", "Gravity", 0.0, 2.0, "%.2f"),
    ("hit_radius", "Radius", 0.0, 0.2, "%.3f m"),
)


class Inspector:
    """name_text: the name field's text (follows the selection until edited)."""

    def __init__(self):
        self.name_text = ""
        self._name_for: tuple | None = None  # (joint, name) the field was filled from
        self._dragging = False
        self._spring_edit: tuple[int, object] | None = None  # (chain root, params) while a slider is held
        self.position_rect: tuple[tuple[float, float], tuple[float, float]] | None = None  # screen min, max

    def draw(self, document: "DocumentState", settings: "ViewSettings") -> None:
        editor, skeleton = document.state.editor, document.skeleton()
        joint = document.selected_joint
        if skeleton is None or joint is None or not 0 <= joint < len(skeleton):
            imgui.text_disabled("Select a joint (click it in the viewport or the Outliner)")
            return
        imgui.begin_disabled(editor is None)
        self._name(document, skeleton, joint)
        self._group(document, skeleton, joint)
        self._position(document, settings, skeleton, joint)
        _, settings.mirror_edits = imgui.checkbox("Mirror edits", settings.mirror_edits)
        mirror = document.mirror_of(joint)
        imgui.set_item_tooltip("Moves (here and with the gizmo) also move the left/right counterpart, mirrored"
                               + (f": {skeleton.names[mirror]}" if mirror is not None else " (this joint has none)"))
        self._parent(document, skeleton, joint)
        imgui.separator_text("Spring chain")
        self._springs(document, editor, joint)
        imgui.end_disabled()

    # ------------------------------------------------------------------ rows
    def _name(self, document, skeleton, joint: int) -> None:
        name = skeleton.names[joint]
        if self._name_for != (joint, name):
            self.name_text, self._name_for = name, (joint, name)
        entered, self.name_text = imgui.input_text("Name", self.name_text, imgui.InputTextFlags_.enter_returns_true)
        if (entered or imgui.is_item_deactivated_after_edit()) and self.name_text.strip() != name:
            new = self.name_text.strip()
            if new:
                document.edit("rename", joint, new, title="Cannot rename the joint")
            self._name_for = None

    def _group(self, document, skeleton, joint: int) -> None:
        current = skeleton.groups[joint]
        if imgui.begin_combo("Group", current):
            for g in GROUPS:
                if imgui.selectable(g, g == current)[0] and g != current:
                    document.edit("set_group", joint, g, title="Cannot change the group")
            imgui.end_combo()

    def _position(self, document, settings, skeleton, joint: int) -> None:
        state = document.state
        shown = state.to_studio(skeleton.positions[joint].astype(np.float64))
        width = imgui.calc_item_width()
        changed, values = imgui.drag_float3(POSITION_FIELD, [float(v) for v in shown], POSITION_SPEED,
                                            format="%.4f")
        lo = imgui.get_item_rect_min()
        self.position_rect = ((lo.x, lo.y), (lo.x + width, imgui.get_item_rect_max().y))  # the three fields
        imgui.set_item_tooltip("Drag, or Ctrl+click to type (metres, as shown in the viewport)")
        editor = state.editor
        if editor is None:
            return
        if imgui.is_item_activated() and not editor.dragging:
            self._dragging = document.edit("begin_drag", joint, mirror=settings.mirror_edits, title=MOVE_ERROR)
        if changed and self._dragging and editor.dragging:
            document.edit("drag_to", state.to_file(np.asarray(values, dtype=np.float64)), title=MOVE_ERROR)
        if self._dragging and imgui.is_item_deactivated():
            self._dragging = False
            if editor.dragging:
                document.edit("end_drag" if imgui.is_item_deactivated_after_edit() else "cancel_drag", title=MOVE_ERROR)

    def _parent(self, document, skeleton, joint: int) -> None:
        p = int(skeleton.parents[joint])
        if p < 0:
            imgui.label_text("Parent", "(root)")
            return
        below = set(_descendants(skeleton, joint))
        if imgui.begin_combo("Parent", skeleton.names[p]):
            for j, name in enumerate(skeleton.names):
                if j == joint or j in below:
                    continue
                if imgui.selectable(f"{name}##parent", j == p)[0] and j != p:
                    document.edit("reparent", joint, j, title="Cannot reparent the joint")
            imgui.end_combo()

    def _springs(self, document, editor, joint: int) -> None:
        root = editor.chain_root_of(joint) if editor is not None else None
        if root is None:
            imgui.text_disabled("Not in a spring chain (body joints follow the motion)")
            return
        skeleton = document.skeleton()
        imgui.text(f"Chain from {skeleton.names[root]}")
        held = self._spring_edit is not None and self._spring_edit[0] == root
        params = self._spring_edit[1] if held else editor.spring_params(root)
        released = False
        for field, label, lo, hi, fmt in SPRING_FIELDS:
            changed, value = imgui.slider_float(label, float(getattr(params, field)), lo, hi, fmt,
                                                imgui.SliderFlags_.always_clamp)
            if changed:
                params = replace(params, **{field: value})
                self._spring_edit = (root, params)
            released |= imgui.is_item_deactivated_after_edit()
        if released and self._spring_edit is not None:
            root_edited, edited = self._spring_edit
            self._spring_edit = None
            document.edit("set_spring_params", root_edited, edited, title="Cannot change the spring")


def _descendants(skeleton, joint: int) -> list[int]:
    """Every joint below `joint` (parents come before children in a skeleton)."""
    below = {joint}
    out = []
    for j in range(joint + 1, len(skeleton)):
        if int(skeleton.parents[j]) in below:
            below.add(j)
            out.append(j)
    return out

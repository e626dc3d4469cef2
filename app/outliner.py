"""The Outliner window: the rig's joints as a tree, grouped by group (body, hair, cloth, accessory).

* A search field filters by name (a flat list of matches per group).
* Click selects (`DocumentState.selected_joint`); double-click, or Rename in the context menu, renames in place.
* Drag a joint onto another to reparent it (imgui drag and drop, payload JOINT_PAYLOAD: the index).
* The context menu: add child, insert joint in bone, delete, snap to cross-section, select mirror.

Inside a group a joint's children in the same group are nested under it; a joint whose parent is
in another group (a hair chain under the head) is a root of its own group. Every edit goes
through `DocumentState.edit` (app/document_state.py), which shows a refused edit as an error and keeps going.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from imgui_bundle import imgui

from drive_core.skeleton import GROUPS

if TYPE_CHECKING:
    from app.document_state import DocumentState

JOINT_PAYLOAD = "DRIVE_JOINT"
FILTER_FIELD = "##joint-filter"
RENAME_FIELD = "##rename"


class Outliner:
    """filter: the search text. renaming: the joint being renamed in place (None: none)."""

    def __init__(self):
        self.filter = ""
        self.renaming: int | None = None
        self.rename_text = ""
        self._focus_rename = False
        self._scroll_to: int | None = None  # the selection changed elsewhere: bring it into view

    def start_rename(self, joint: int, name: str) -> None:
        self.renaming, self.rename_text, self._focus_rename = joint, name, True

    def reveal(self, joint: int | None) -> None:
        """Open the tree down to `joint` and scroll to it (a selection made in the viewport)."""
        self._scroll_to = joint

    # ------------------------------------------------------------------ drawing
    def draw(self, document: "DocumentState") -> None:
        skeleton = document.skeleton()
        if skeleton is None:
            imgui.text_disabled("No rig (predict one in the Rig panel, or load one)")
            return
        imgui.set_next_item_width(-1)
        _, self.filter = imgui.input_text_with_hint(FILTER_FIELD, "Search joints", self.filter)
        needle = self.filter.strip().lower()
        path = set(self._ancestors(skeleton, self._scroll_to)) if self._scroll_to is not None else set()
        imgui.begin_child("##joints")
        imgui.push_style_var(imgui.StyleVar_.indent_spacing, imgui.get_font_size() * 0.8)  # deep chains stay readable
        for group in GROUPS:
            members = [j for j, g in enumerate(skeleton.groups) if g == group]
            if not members:
                continue
            if needle:
                shown = [j for j in members if needle in skeleton.names[j].lower()]
                imgui.set_next_item_open(True)
                if imgui.tree_node_ex(f"{group} ({len(shown)} of {len(members)})###group-{group}"):
                    for j in shown:
                        self._joint(document, skeleton, j, [], path)
                    imgui.tree_pop()
                continue
            if path & set(members):
                imgui.set_next_item_open(True)
            if imgui.tree_node_ex(f"{group} ({len(members)})###group-{group}", imgui.TreeNodeFlags_.default_open):
                children = {j: [] for j in members}
                roots = []
                for j in members:
                    p = int(skeleton.parents[j])
                    (children[p] if p in children else roots).append(j)
                for j in roots:
                    self._subtree(document, skeleton, j, children, path)
                imgui.tree_pop()
        imgui.pop_style_var()
        imgui.end_child()
        self._scroll_to = None

    def _subtree(self, document, skeleton, joint: int, children: dict[int, list[int]], path: set[int]) -> None:
        if self._joint(document, skeleton, joint, children[joint], path):
            for c in children[joint]:
                self._subtree(document, skeleton, c, children, path)
            imgui.tree_pop()

    def _joint(self, document, skeleton, joint: int, kids: list[int], path: set[int]) -> bool:
        """One row (the node's id is the joint's name); returns whether it is an open node with
        children (the caller pops it)."""
        name = skeleton.names[joint]
        flags = imgui.TreeNodeFlags_.open_on_arrow | imgui.TreeNodeFlags_.span_avail_width \
            | imgui.TreeNodeFlags_.default_open
        if not kids:
            flags |= imgui.TreeNodeFlags_.leaf | imgui.TreeNodeFlags_.no_tree_push_on_open
        if document.selected_joint == joint:
            flags |= imgui.TreeNodeFlags_.selected
        if joint in path and kids:
            imgui.set_next_item_open(True)
        renaming = self.renaming == joint
        opened = imgui.tree_node_ex(name, flags, "" if renaming else name)
        if self._scroll_to == joint:
            imgui.set_scroll_here_y()
        if renaming:
            imgui.same_line()
            self._rename_field(document, joint)
        else:
            if imgui.is_item_clicked() and not imgui.is_item_toggled_open():
                document.select(joint)
            if imgui.is_item_hovered() and imgui.is_mouse_double_clicked(imgui.MouseButton_.left):
                self.start_rename(joint, name)
            self._drag_and_drop(document, skeleton, joint)
            self._context_menu(document, skeleton, joint)
        return opened and bool(kids)

    def _rename_field(self, document, joint: int) -> None:
        """In place of the name: Enter renames, Escape or clicking elsewhere keeps the old name."""
        if self._focus_rename:
            imgui.set_keyboard_focus_here()
            self._focus_rename = False
        imgui.set_next_item_width(-1)
        entered, self.rename_text = imgui.input_text(RENAME_FIELD, self.rename_text,
                                                     imgui.InputTextFlags_.enter_returns_true
                                                     | imgui.InputTextFlags_.auto_select_all)
        if entered:
            new = self.rename_text.strip()
            self.renaming = None
            if new:
                document.edit("rename", joint, new, title="Cannot rename the joint")
        elif imgui.is_item_deactivated() or imgui.is_key_pressed(imgui.Key.escape):
            self.renaming = None

    def _drag_and_drop(self, document, skeleton, joint: int) -> None:
        if imgui.begin_drag_drop_source():
            imgui.set_drag_drop_payload_py_id(JOINT_PAYLOAD, joint)
            imgui.text(f"Reparent {skeleton.names[joint]}")
            imgui.end_drag_drop_source()
        if imgui.begin_drag_drop_target():
            payload = imgui.accept_drag_drop_payload_py_id(JOINT_PAYLOAD)
            if payload is not None and int(payload.data_id) != joint:
                child = int(payload.data_id)
                document.edit("reparent", child, joint, title="Cannot reparent the joint")
            imgui.end_drag_drop_target()

    def _context_menu(self, document, skeleton, joint: int) -> None:
        if not imgui.begin_popup_context_item():
            return
        document.select(joint)
        imgui.text_disabled(skeleton.names[joint])
        imgui.separator()
        if imgui.menu_item_simple("Rename"):
            self.start_rename(joint, skeleton.names[joint])
        if imgui.menu_item_simple("Add child"):
            document.add_child(joint)
        if imgui.menu_item_simple("Insert joint in bone", enabled=bool(skeleton.parents[joint] >= 0)):
            document.insert_in_bone(joint)
        if imgui.menu_item_simple("Snap to cross-section"):
            document.snap_to_section(joint)
        mirror = document.mirror_of(joint)
        if imgui.menu_item_simple("Select mirror", enabled=mirror is not None):
            document.select(mirror)
        imgui.separator()
        if imgui.menu_item_simple("Delete", "Del", enabled=bool(skeleton.parents[joint] >= 0)):
            document.delete_joint(joint)
        imgui.end_popup()

    @staticmethod
    def _ancestors(skeleton, joint: int | None) -> list[int]:
        out = []
        while joint is not None and 0 <= joint < len(skeleton):
            out.append(joint)
            p = int(skeleton.parents[joint])
            joint = p if p >= 0 else None
        return out

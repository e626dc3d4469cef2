"""One GUI scenario in two phases, each in its own process under Xvfb (tests/test_gui.py runs both
with the same config and state folders, so the second sees what the first left).

    python tests/gui_scenarios/project.py edit SPLATS.ply RIG.rig.json OUT_DIR
    python tests/gui_scenarios/project.py recover SPLATS.ply RIG.rig.json OUT_DIR

edit: the Outliner (search, click to select, double-click rename, Edit > Undo with its label,
Ctrl+Y / Ctrl+Shift+Z redo, drag-and-drop reparent, context menu Add child, Delete key, Select
mirror), the Inspector's spring stiffness, File > Save project as (typed path), then an unsaved
move and quitting: the exit keeps a recovery copy.
recover: the start offers the recovery copy (Recover), which brings the unsaved move back; then a
project whose source file moved is opened (File > Open project) and located through the modal.
Writes OUT_DIR/project_{edit,recover}.json and screenshots; the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from imgui_bundle import imgui
from imgui_bundle.immapp import testing

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.outliner import FILTER_FIELD  # noqa: E402
from app.project_dialogs import LOCATE_FIELD, LOCATE_POPUP, PROJECT_PATH_FIELD, RECOVERY_POPUP  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import settle, slow_double_clicks, wait_until, with_watchdog  # noqa: E402

HAIR = "J_Sec_Hair1_02"
RENAMED = "Hair_Front_02"
MOVED = "J_Bip_L_LowerArm"
MOVE_BY = np.array([0.0, 0.05, 0.0])
RESKIN_TIMEOUT_S = 240.0  # the first re-skin imports torch and loads the models (shared, loaded cores)


def popup_ref(name: str) -> str:
    return "//" + name[name.index("###"):]  # a window titled "Title###id" is found by its id


def edit_phase(splats: Path, rig: Path, out: Path) -> dict:
    studio = Studio(splats, initial_rig=rig)
    document = studio.document
    report: dict = {}

    def names():
        return list(document.skeleton().names)

    def selected_name():
        return names()[document.selected_joint] if document.selected_joint is not None else None

    def scenario(ctx) -> None:
        settle(ctx, lambda: studio.state.rig is not None and studio.viewport.has_splats, "the rig to load")
        report["recovery_offered_at_start"] = studio.files.recovery_offer is not None
        n = len(names())
        ctx.set_ref("//Outliner")
        ctx.item_input_value(FILTER_FIELD, "Hair1")
        settle(ctx, lambda: studio.outliner.filter == "Hair1", "the Outliner filter")
        report["filter"] = {"text": studio.outliner.filter, "shows_hair": ctx.item_exists(f"**/{HAIR}"),
                            "hides_head": not ctx.item_exists("**/J_Bip_C_Head")}
        ctx.item_input_value(FILTER_FIELD, "")
        settle(ctx, lambda: studio.outliner.filter == "", "the Outliner filter cleared")

        ctx.item_click(f"**/{HAIR}")
        report["selected_by_click"] = selected_name() == HAIR
        with slow_double_clicks():
            ctx.item_double_click(f"**/{HAIR}")
        settle(ctx, lambda: studio.outliner.renaming is not None, "the rename field", frames=1)
        report["renaming"] = studio.outliner.renaming is not None
        ctx.key_chars_replace_enter(RENAMED)
        # the menu item below is labelled with the step it undoes: wait for the rename to be that step
        settle(ctx, lambda: studio.outliner.renaming is None and document.undo_label() is not None, "the rename")
        after_rename = names()
        editor = studio.state.editor
        label = editor.undo_label()
        report["rename"] = {"renamed": RENAMED in after_rename and HAIR not in after_rename, "undo_label": label}
        ctx.menu_click(f"//##MainMenuBar/Edit/Undo {label}")
        settle(ctx, lambda: HAIR in names(), "Edit > Undo")
        report["undo_from_menu"] = HAIR in names()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.y)
        settle(ctx, lambda: RENAMED in names(), "Ctrl+Y")
        report["redo_ctrl_y"] = RENAMED in names()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        settle(ctx, lambda: HAIR in names(), "Ctrl+Z")
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.mod_shift | imgui.Key.z)
        settle(ctx, lambda: RENAMED in names(), "Ctrl+Shift+Z")
        report["redo_ctrl_shift_z"] = RENAMED in names()

        sk = document.skeleton()
        before_parent = sk.names[sk.parents[sk.index("J_Sec_Hair2_01")]]
        ctx.item_drag_and_drop("**/J_Sec_Hair2_01", "**/J_Bip_C_Neck")
        settle(ctx, lambda: document.skeleton() is not sk, "the reparent")
        sk = document.skeleton()
        report["reparent"] = {"before": before_parent, "after": sk.names[sk.parents[sk.index("J_Sec_Hair2_01")]],
                              "undo_label": editor.undo_label(), "skin_stale": editor.skin_stale}
        # the skin is recomputed in the background (shipped models) and installed
        start, skin_revision = time.monotonic(), studio.state.skin_revision
        while editor.skin_stale and time.monotonic() - start < RESKIN_TIMEOUT_S:
            ctx.yield_()
        report["reskin"] = {"stale_after": editor.skin_stale, "seconds": time.monotonic() - start,
                            "skin_revision_moved": studio.state.skin_revision != skin_revision,
                            "status": studio.state.status}
        testing.capture(ctx, str(out / "project_outliner.png"), window="Outliner")

        ctx.item_click("**/J_Bip_C_Head", imgui.MouseButton_.right)
        ctx.item_click("//$FOCUSED/Add child")
        settle(ctx, lambda: len(names()) != n, "Add child")
        report["add_child"] = {"joints": len(names()), "was": n, "selected": selected_name()}
        ctx.mouse_move("//Outliner")  # keys go to the studio, not a text field
        ctx.key_press(imgui.Key.delete)
        settle(ctx, lambda: len(names()) == n, "the Delete key")
        report["delete_key"] = {"joints": len(names()), "selected": selected_name()}

        ctx.item_click("**/J_Bip_L_UpperArm", imgui.MouseButton_.right)
        ctx.item_click("//$FOCUSED/Select mirror")
        settle(ctx, lambda: selected_name() not in (None, "J_Bip_L_UpperArm"), "Select mirror")
        report["mirror_selected"] = selected_name()

        ctx.item_click("**/J_Sec_Hair1_01")
        settle(ctx, lambda: selected_name() == "J_Sec_Hair1_01", "the click on J_Sec_Hair1_01")
        root = editor.chain_root_of(document.selected_joint)
        ctx.set_ref("//Inspector")
        spring_label = editor.undo_label()
        ctx.item_input_value("Stiffness", 2.5)
        settle(ctx, lambda: editor.undo_label() != spring_label, "the spring setting")
        report["spring"] = {"stiffness": editor.spring_params(root).stiffness, "undo_label": editor.undo_label()}
        testing.capture(ctx, str(out / "project_inspector.png"), window="Inspector")

        project = out / "scene.drive"
        ctx.menu_click("//##MainMenuBar/File/Save project as...")
        settle(ctx, lambda: studio.files.project_path_action == "save", "the project path modal")
        ctx.item_input_value(f"//$FOCUSED/{PROJECT_PATH_FIELD}", str(project))
        settle(ctx, lambda: studio.state.project_path is not None or studio.state.error is not None, "the save")
        report["saved"] = {"path": str(project), "exists": project.is_file(),
                           "project_path": str(studio.state.project_path), "modified": studio.state.modified}

        # an unsaved move, then quit: the exit keeps a recovery copy
        j = document.skeleton().index(MOVED)
        target = document.skeleton().positions[j] + MOVE_BY
        document.edit("move", j, target)
        report["unsaved_move"] = {"joint": MOVED, "position": [float(v) for v in document.skeleton().positions[j]],
                                  "modified": studio.state.modified}

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=360.0)
    testing.run(test_function=scenario, runner_params=params)
    from app.project import find_recovery

    report["recovery_after_exit"] = str(find_recovery())
    report["recent_files"] = studio.files.prefs.recent_files
    return report


def recover_phase(splats: Path, rig: Path, out: Path) -> dict:
    studio = Studio()
    report: dict = {}
    moved_source = out / "moved" / "char_moved.ply"

    def scenario(ctx) -> None:
        recover = f"{popup_ref(RECOVERY_POPUP)}/Recover"
        wait_until(ctx, lambda: ctx.item_exists(recover), "the recovery modal")
        report["offered"] = str(studio.files.recovery_offer)
        report["modal_shown"] = ctx.item_exists(recover)
        ctx.item_click(recover)
        settle(ctx, lambda: studio.state.rig is not None and studio.viewport.has_splats, "the recovered work")
        sk = studio.document.skeleton()
        report["recovered"] = {"position": [float(v) for v in sk.positions[sk.index(MOVED)]],
                               "project_path": str(studio.state.project_path), "modified": studio.state.modified,
                               "renamed_kept": RENAMED in sk.names}
        testing.capture(ctx, str(out / "project_recovered.png"))

        # the saved project's source moves away: opening it asks where it went
        moved_source.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(splats), moved_source)
        ctx.menu_click("//##MainMenuBar/File/Open project...")
        settle(ctx, lambda: studio.files.project_path_action == "open", "the project path modal")
        ctx.item_input_value(f"//$FOCUSED/{PROJECT_PATH_FIELD}", str(out / "scene.drive"))
        settle(ctx, lambda: studio.files.pending_project is not None or studio.state.error is not None,
               "the missing source to be asked for", frames=3)
        report["locate_asked"] = studio.files.pending_project is not None
        testing.capture(ctx, str(out / "project_locate.png"))
        ctx.item_input_value(f"{popup_ref(LOCATE_POPUP)}/{LOCATE_FIELD}", str(moved_source))
        wait_until(ctx, lambda: studio.state.document is not None and studio.state.document.source == moved_source
                   and studio.state.rig is not None, "the located project")
        sk = studio.document.skeleton()
        report["located"] = {"source": str(studio.state.document.source), "locate_closed": studio.files.pending_project is None,
                             "saved_position": [float(v) for v in sk.positions[sk.index(MOVED)]],
                             "error": studio.state.error}

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=360.0)
    testing.run(test_function=scenario, runner_params=params)
    shutil.move(str(moved_source), splats)
    return report


def main(phase: str, splats: Path, rig: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    report = (edit_phase if phase == "edit" else recover_phase)(splats, rig, out)
    (out / f"project_{phase}.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]))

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
from tests.gui_scenarios.open_file import wait_until  # noqa: E402

HAIR = "J_Sec_Hair1_02"
RENAMED = "Hair_Front_02"
MOVED = "J_Bip_L_LowerArm"
MOVE_BY = np.array([0.0, 0.05, 0.0])
RESKIN_TIMEOUT_S = 90.0  # the first re-skin imports torch and loads the models


def popup_ref(name: str) -> str:
    return "//" + name[name.index("###"):]  # a window titled "Title###id" is found by its id


def edit_phase(splats: Path, rig: Path, out: Path) -> dict:
    studio = Studio(splats, initial_rig=rig)
    report: dict = {}

    def names():
        return list(studio.skeleton().names)

    def scenario(ctx) -> None:
        wait_until(ctx, lambda: studio.state.rig is not None and studio.viewport.has_splats, "the rig to load")
        ctx.yield_(2)
        report["recovery_offered_at_start"] = studio.files.recovery_offer is not None
        n = len(names())
        ctx.set_ref("//Outliner")
        ctx.item_input_value(FILTER_FIELD, "Hair1")
        ctx.yield_(2)
        report["filter"] = {"text": studio.outliner.filter, "shows_hair": ctx.item_exists(f"**/{HAIR}"),
                            "hides_head": not ctx.item_exists("**/J_Bip_C_Head")}
        ctx.item_input_value(FILTER_FIELD, "")
        ctx.yield_(2)

        ctx.item_click(f"**/{HAIR}")
        report["selected_by_click"] = studio.selected_joint is not None and names()[studio.selected_joint] == HAIR
        ctx.item_double_click(f"**/{HAIR}")
        ctx.yield_(2)
        report["renaming"] = studio.outliner.renaming is not None
        ctx.key_chars_replace_enter(RENAMED)
        ctx.yield_(2)
        after_rename = names()
        editor = studio.state.editor
        label = editor.undo_label()
        report["rename"] = {"renamed": RENAMED in after_rename and HAIR not in after_rename, "undo_label": label}
        ctx.menu_click(f"//##MainMenuBar/Edit/Undo {label}")
        ctx.yield_(2)
        report["undo_from_menu"] = HAIR in names()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.y)
        ctx.yield_(2)
        report["redo_ctrl_y"] = RENAMED in names()
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.mod_shift | imgui.Key.z)
        ctx.yield_(2)
        report["redo_ctrl_shift_z"] = RENAMED in names()

        sk = studio.skeleton()
        before_parent = sk.names[sk.parents[sk.index("J_Sec_Hair2_01")]]
        ctx.item_drag_and_drop("**/J_Sec_Hair2_01", "**/J_Bip_C_Neck")
        ctx.yield_(2)
        sk = studio.skeleton()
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
        ctx.yield_(2)
        report["add_child"] = {"joints": len(names()), "was": n,
                               "selected": names()[studio.selected_joint] if studio.selected_joint is not None else None}
        ctx.mouse_move("//Outliner")  # keys go to the studio, not a text field
        ctx.key_press(imgui.Key.delete)
        ctx.yield_(2)
        report["delete_key"] = {"joints": len(names()),
                                "selected": names()[studio.selected_joint] if studio.selected_joint is not None else None}

        ctx.item_click("**/J_Bip_L_UpperArm", imgui.MouseButton_.right)
        ctx.item_click("//$FOCUSED/Select mirror")
        ctx.yield_(2)
        report["mirror_selected"] = names()[studio.selected_joint] if studio.selected_joint is not None else None

        ctx.item_click("**/J_Sec_Hair1_01")
        ctx.yield_(2)
        root = editor.chain_root_of(studio.selected_joint)
        ctx.set_ref("//Inspector")
        ctx.item_input_value("Stiffness", 2.5)
        ctx.yield_(2)
        report["spring"] = {"stiffness": editor.spring_params(root).stiffness, "undo_label": editor.undo_label()}
        testing.capture(ctx, str(out / "project_inspector.png"), window="Inspector")

        project = out / "scene.drive"
        ctx.menu_click("//##MainMenuBar/File/Save project as...")
        ctx.yield_(2)
        ctx.item_input_value(f"//$FOCUSED/{PROJECT_PATH_FIELD}", str(project))
        ctx.yield_(2)
        report["saved"] = {"path": str(project), "exists": project.is_file(),
                           "project_path": str(studio.state.project_path), "modified": studio.state.modified}

        # an unsaved move, then quit: the exit keeps a recovery copy
        j = studio.skeleton().index(MOVED)
        target = studio.skeleton().positions[j] + MOVE_BY
        studio.edit("move", j, target)
        ctx.yield_(2)
        report["unsaved_move"] = {"joint": MOVED, "position": [float(v) for v in studio.skeleton().positions[j]],
                                  "modified": studio.state.modified}

    testing.run(test_function=scenario, runner_params=build_runner_params(studio, ini_disable=True, idling=False))
    from app.project import find_recovery

    report["recovery_after_exit"] = str(find_recovery())
    report["recent_files"] = studio.files.prefs.recent_files
    return report


def recover_phase(splats: Path, rig: Path, out: Path) -> dict:
    studio = Studio()
    report: dict = {}
    moved_source = out / "moved" / "char_moved.ply"

    def scenario(ctx) -> None:
        ctx.yield_(3)
        report["offered"] = str(studio.files.recovery_offer)
        report["modal_shown"] = ctx.item_exists(f"{popup_ref(RECOVERY_POPUP)}/Recover")
        ctx.item_click(f"{popup_ref(RECOVERY_POPUP)}/Recover")
        wait_until(ctx, lambda: studio.state.rig is not None and studio.viewport.has_splats, "the recovered work")
        ctx.yield_(2)
        sk = studio.skeleton()
        report["recovered"] = {"position": [float(v) for v in sk.positions[sk.index(MOVED)]],
                               "project_path": str(studio.state.project_path), "modified": studio.state.modified,
                               "renamed_kept": RENAMED in sk.names}
        testing.capture(ctx, str(out / "project_recovered.png"))

        # the saved project's source moves away: opening it asks where it went
        moved_source.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(splats), moved_source)
        ctx.menu_click("//##MainMenuBar/File/Open project...")
        ctx.yield_(2)
        ctx.item_input_value(f"//$FOCUSED/{PROJECT_PATH_FIELD}", str(out / "scene.drive"))
        ctx.yield_(3)
        report["locate_asked"] = studio.files.pending_project is not None
        testing.capture(ctx, str(out / "project_locate.png"))
        ctx.item_input_value(f"{popup_ref(LOCATE_POPUP)}/{LOCATE_FIELD}", str(moved_source))
        wait_until(ctx, lambda: studio.state.document is not None and studio.state.document.source == moved_source
                   and studio.state.rig is not None, "the located project")
        sk = studio.skeleton()
        report["located"] = {"source": str(studio.state.document.source), "locate_closed": studio.files.pending_project is None,
                             "saved_position": [float(v) for v in sk.positions[sk.index(MOVED)]],
                             "error": studio.state.error}

    testing.run(test_function=scenario, runner_params=build_runner_params(studio, ini_disable=True, idling=False))
    shutil.move(str(moved_source), splats)
    return report


def main(phase: str, splats: Path, rig: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    report = (edit_phase if phase == "edit" else recover_phase)(splats, rig, out)
    (out / f"project_{phase}.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]))

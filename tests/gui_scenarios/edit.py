"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/edit.py OUT_DIR SCREENSHOT_DIR

Opens the bundled demo character with File > Open demo, predicts its rig with the shipped models
(timing every UI frame meanwhile), clicks a joint's projected position in the viewport to select
it, drags the Inspector's X position field (one undo step), presses Ctrl+Z, drags the joint with
the gizmo's centre handle and presses Ctrl+Z again, shows the weights heat map, plays the bundled
"walk" clip (timing the frames), and exports a 1-second MP4 from the Export window.
Writes OUT_DIR/edit.json (what it saw) and screenshots of the window and each panel to
SCREENSHOT_DIR; the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from imgui_bundle import imgui
from imgui_bundle.immapp import testing

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.export_dialog import VIDEO_PATH_FIELD  # noqa: E402
from app.main import build_runner_params  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import settle, wait_until, with_watchdog  # noqa: E402

JOINT = "J_Bip_L_LowerArm"  # the left elbow: well apart from other joints in the demo's T-pose
RIG_TIMEOUT_S = 300.0
EXPORT_TIMEOUT_S = 300.0
PLAY_CLIP_SECONDS = 1.0  # of the clip to play through (and at least MIN_POSES poses shown)
MIN_POSES = 3


def frames_while(ctx, busy, timeout: float, what: str) -> list[float]:
    """Yield frames while `busy()`; the wall time of each, in ms."""
    frame_ms, deadline, last = [], time.monotonic() + timeout, time.perf_counter()
    while busy():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        ctx.yield_()
        now = time.perf_counter()
        frame_ms.append((now - last) * 1000.0)
        last = now
    return frame_ms


def main(out: Path, shots: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    shots.mkdir(parents=True, exist_ok=True)
    studio = Studio()
    report: dict = {}

    def shot(ctx, name: str, window: str | None = None) -> None:
        testing.capture(ctx, str(shots / f"{name}.png"), window=window)

    def joint_pixel(j: int) -> tuple[float, float]:
        return tuple(float(v) for v in studio.viewport.overlay_pixels[j])

    def park_mouse(ctx) -> None:
        """Over the view, away from the gizmo (the view's button is absent while the gizmo is hovered)."""
        (ox, oy), (w, h) = studio.viewport.image_rect
        ctx.mouse_move_to_pos((ox + 0.92 * w, oy + 0.92 * h))

    def scenario(ctx) -> None:
        state = studio.state
        ctx.menu_click("//##MainMenuBar/File/Open demo")
        wait_until(ctx, lambda: state.document is not None and studio.viewport.has_splats, "the demo to load")
        report["splats"] = len(state.document.gaussians)

        # rig with the shipped models; the UI keeps drawing (every frame timed)
        ctx.set_ref("//Rig")
        ctx.item_click("Predict")
        park_mouse(ctx)
        rig_ms = frames_while(ctx, lambda: studio.prediction.busy, RIG_TIMEOUT_S, "the rig prediction")
        settle(ctx, lambda: state.rig is not None or state.error is not None, "the predicted rig")
        report["rig"] = {"frames": len(rig_ms), "worst_frame_ms": max(rig_ms, default=0.0),
                         "median_frame_ms": float(np.median(rig_ms)) if rig_ms else 0.0,
                         "joints": len(state.rig.skeleton) if state.rig else None, "error": state.error}
        document = studio.document
        sk = document.skeleton()
        j = sk.index(JOINT)

        # select by clicking the joint's projected position
        ctx.mouse_move_to_pos(joint_pixel(j))
        ctx.mouse_click(0)
        settle(ctx, lambda: document.selected_joint is not None, "the click to select a joint")
        report["selected"] = document.selected_joint
        report["selected_name"] = sk.names[document.selected_joint] if document.selected_joint is not None else None
        park_mouse(ctx)
        shot(ctx, "edit_window_selected")
        shot(ctx, "outliner", "Outliner")
        shot(ctx, "inspector", "Inspector")

        # drag the Inspector's X field: one undo step
        editor = state.editor
        before = editor.skeleton.positions[j].copy()
        (x0, y0), (x1, y1) = studio.inspector.position_rect
        ctx.mouse_move_to_pos((x0 + (x1 - x0) / 6.0, 0.5 * (y0 + y1)))  # the middle of the X field
        ctx.mouse_drag_with_delta((50.0, 0.0))
        settle(ctx, lambda: not editor.dragging and not np.array_equal(editor.skeleton.positions[j], before),
               "the Inspector drag to end")
        after = editor.skeleton.positions[j].copy()
        report["inspector_drag"] = {
            "moved_m": float(np.linalg.norm(after - before)), "undo_label": editor.undo_label(),
            "dragging_after": editor.dragging, "skin_stale": editor.skin_stale,
            "moved_in_view_x": float(state.to_studio(after)[0] - state.to_studio(before)[0]),
        }
        park_mouse(ctx)
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        settle(ctx, lambda: editor.redo_label() is not None, "Ctrl+Z to undo the Inspector drag")
        report["inspector_undo"] = {"exactly_back": bool(np.array_equal(editor.skeleton.positions[j], before)),
                                    "redo_label": editor.redo_label(), "status": state.status}

        # drag the joint with the gizmo's centre handle (moves in the screen plane), then undo
        report["gizmo_target"] = studio.gizmo.active is False
        ctx.mouse_move_to_pos(joint_pixel(j))
        settle(ctx, studio.gizmo.hovered, "the mouse over the gizmo", frames=1)
        report["gizmo_hovered"] = studio.gizmo.hovered()
        ctx.mouse_drag_with_delta((30.0, -25.0))
        settle(ctx, lambda: not editor.dragging and not np.array_equal(editor.skeleton.positions[j], before),
               "the gizmo drag to end")
        moved = editor.skeleton.positions[j].copy()
        report["gizmo_drag"] = {"moved_m": float(np.linalg.norm(moved - before)), "undo_label": editor.undo_label(),
                                "dragging_after": editor.dragging,
                                "selected_after": document.selected_joint}
        park_mouse(ctx)
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        settle(ctx, lambda: editor.redo_label() is not None, "Ctrl+Z to undo the gizmo drag")
        report["gizmo_undo"] = {"exactly_back": bool(np.array_equal(editor.skeleton.positions[j], before))}

        # the selected joint's weights as a heat map
        ctx.set_ref("//Rig")
        ctx.item_check("Weights")
        park_mouse(ctx)

        def heat_map() -> bool:
            return studio.variant.shown is not None and studio.variant.shown[2] is not None

        settle(ctx, heat_map, "the weights heat map")
        report["heat_map_shown"] = heat_map()
        shot(ctx, "edit_weights_heat_map")
        ctx.item_uncheck("//Rig/Weights")
        settle(ctx, lambda: not heat_map(), "the splats' own colours")

        # play the bundled walk
        ctx.set_ref("//Motion")
        ctx.item_click("**/walk")
        motion = studio.motion
        wait_until(ctx, lambda: not motion.baking and motion.playback.clip is not None, "walk to bake")
        ctx.item_click("**/Play")
        park_mouse(ctx)
        pb, rendered = motion.playback, studio.viewport.frames_rendered
        poses, clip_seconds, last_time, start = set(), 0.0, pb.time, time.perf_counter()

        def played_through() -> bool:
            nonlocal clip_seconds, last_time
            duration = pb.clip.frames / pb.clip.fps
            clip_seconds += (pb.time - last_time) % duration  # (the clip loops)
            last_time = pb.time
            poses.add(studio.viewport.pose_key)
            return clip_seconds >= PLAY_CLIP_SECONDS and len(poses) >= MIN_POSES

        wait_until(ctx, played_through, f"{PLAY_CLIP_SECONDS} s of walk")
        seconds = time.perf_counter() - start
        report["playback"] = {"seconds": seconds, "renders": studio.viewport.frames_rendered - rendered,
                              "fps": (studio.viewport.frames_rendered - rendered) / seconds,
                              "distinct_poses": len(poses), "clip_seconds_advanced": clip_seconds,
                              "playing": pb.playing}
        shot(ctx, "motion", "Motion")
        ctx.set_ref("//Motion")
        ctx.item_click("**/Pause")

        # export a 1-second MP4 from the Export window
        video = out / "edit_export.mp4"
        video.unlink(missing_ok=True)
        ctx.menu_click("//##MainMenuBar/File/Export...")
        settle(ctx, lambda: studio.export_dialog.open, "the Export window")
        ctx.set_ref("//Export")
        ctx.item_input_value(VIDEO_PATH_FIELD, str(video))
        ctx.item_uncheck("Whole clip")
        ctx.item_click("Export video")
        job = studio.exporter.job
        report["export_busy_after_click"] = job.busy  # started by the click, running on its worker
        shot(ctx, "export", "Export")
        export_ms = frames_while(ctx, lambda: job.busy, EXPORT_TIMEOUT_S, "the export")
        settle(ctx, lambda: state.status.startswith("Exported") or state.error is not None, "the export's result")
        settings = studio.export_dialog.settings(studio.exporter)
        report["export"] = {"path": str(video), "status": state.status, "error": state.error,
                            "fps": settings.fps, "size": list(settings.size),
                            "worst_frame_ms": max(export_ms, default=0.0)}
        shot(ctx, "edit_window_final")
        shot(ctx, "rig_panel", "Rig")

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=1000.0)
    testing.run(test_function=scenario, runner_params=params)
    (out / "edit.json").write_text(json.dumps(report, indent=1))
    figures = {"worst_frame_ms_while_rigging": report.get("rig", {}).get("worst_frame_ms"),
               "median_frame_ms_while_rigging": report.get("rig", {}).get("median_frame_ms"),
               "playback_fps": report.get("playback", {}).get("fps"), "splats": report.get("splats")}
    print(json.dumps(figures))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))

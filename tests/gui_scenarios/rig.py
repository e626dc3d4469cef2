"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/rig.py SPLATS.ply OUT_DIR

Starts the studio on SPLATS.ply, clicks "Predict" in the Rig panel and lets frames run while the
worker rigs (timing every frame), captures the window with the skeleton overlay, turns X-ray off
and on, saves the rig through the typed path, clicks "Re-sample" and waits for the next rig, then
sets 50 sampling steps, clicks "Predict" and "Cancel" at once.
Writes OUT_DIR/rig.json (what it saw), OUT_DIR/rig_window.png, OUT_DIR/rig_window_xray_off.png
OUT_DIR/rig_window_progress.png (during the re-sample) and OUT_DIR/rig_window_playing.png (the
bundled "walk" clip baked onto the predicted rig, overlay posed); the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from imgui_bundle.immapp import testing

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.panels import SAVE_FIELD  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import play_through, settle, wait_until, with_watchdog  # noqa: E402

RIG_TIMEOUT_S = 240.0  # the first prediction imports torch and loads the models (shared, loaded cores)
PLAY_FRAMES = 12  # clip frames to play before pausing


def main(splats: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {}

    def idle_frames(ctx, count: int) -> dict:
        """Wall time of `count` frames with nothing in the background (the baseline)."""
        frame_ms, last = [], time.perf_counter()
        for _ in range(count):
            ctx.yield_()
            now = time.perf_counter()
            frame_ms.append((now - last) * 1000.0)
            last = now
        return {"frames": count, "worst_frame_ms": max(frame_ms), "median_frame_ms": float(np.median(frame_ms))}

    def run_until_rigged(ctx, what: str, capture_at: tuple[str, ...] = ()) -> dict:
        """Frames until the prediction in flight is over; every frame's wall time meanwhile.
        capture_at: also capture the window (progress bar showing) once one of these stages runs."""
        frame_ms, stages, worst_by_stage = [], [], {}
        deadline = time.monotonic() + RIG_TIMEOUT_S
        last = time.perf_counter()
        while studio.prediction.busy:
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}")
            ctx.yield_()
            now = time.perf_counter()
            frame_ms.append((now - last) * 1000.0)
            last = now
            stage = studio.prediction.progress[0]
            worst_by_stage[stage] = round(max(worst_by_stage.get(stage, 0.0), frame_ms[-1]), 1)
            if studio.prediction.busy and (not stages or stages[-1] != stage):
                stages.append(stage)
            if stage in capture_at and studio.prediction.busy:
                capture_at = ()
                testing.capture(ctx, str(out / "rig_window_progress.png"))
                last = time.perf_counter()  # the capture's own frames are not the app's
        ctx.yield_(2)  # the result, taken at the start of a frame, drawn
        return {"frames": len(frame_ms), "worst_frame_ms": max(frame_ms, default=0.0),
                "median_frame_ms": float(np.median(frame_ms)) if frame_ms else 0.0, "stages_seen": stages,
                "worst_ms_by_stage": worst_by_stage}

    def rig_facts() -> dict:
        state = studio.state
        rig = state.rig
        if rig is None:
            return {"rig": None}
        sk = rig.skeleton
        body = [n for n, g in zip(sk.names, sk.groups) if g == "body"]
        original = state.document.original.means
        return {
            "rig": True, "joints": len(sk), "body_joints": len(body),
            "body_named_j_bip": all(n.startswith("J_Bip_") for n in body),
            "groups": sorted(set(sk.groups)), "skin_points": len(rig.skin), "splats": len(original),
            "skin_points_are_original_means": bool(np.array_equal(rig.skin.points, original.astype(np.float32))),
            "weights_sum_to_1": bool(np.allclose(rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-4)),
            "joint_index_in_range": bool(rig.skin.joint_index.max() < len(sk)),
            "rig_revision": state.rig_revision, "seed": state.rig_info.seed if state.rig_info else None,
            "timings": dict(state.rig_info.timings) if state.rig_info else {},
            "warnings": list(state.rig_info.warnings) if state.rig_info else [],
            "positions_head": sk.positions[:3].round(4).tolist(), "error": state.error, "status": state.status,
        }

    def scenario(ctx) -> None:
        settle(ctx, lambda: studio.state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        report["idle"] = idle_frames(ctx, 20)
        ctx.set_ref("//Rig")
        ctx.item_click("Predict")
        report["busy_after_click"] = studio.prediction.busy
        report["predict"] = run_until_rigged(ctx, "the first prediction")
        report["first"] = rig_facts()
        report["overlay"] = dict(studio.viewport.overlay_stats)
        ctx.mouse_move("//Viewport/##view")  # no tooltip in the picture
        ctx.yield_(2)  # the mouse moved: its tooltip gone
        testing.capture(ctx, str(out / "rig_window.png"))

        settings = studio.settings
        ctx.item_click("X-ray")  # off: what lies behind the splats is hidden
        ctx.mouse_move("//Viewport/##view")
        settle(ctx, lambda: not settings.xray, "X-ray off")
        report["xray_off"] = {"xray": settings.xray, **studio.viewport.overlay_stats}
        testing.capture(ctx, str(out / "rig_window_xray_off.png"))
        ctx.item_click("X-ray")
        ctx.item_click("Show skeleton")
        settle(ctx, lambda: settings.xray and not settings.show_skeleton, "the skeleton hidden")
        report["show_skeleton_after_toggle"] = settings.show_skeleton
        ctx.item_click("Show skeleton")
        settle(ctx, lambda: settings.show_skeleton, "the skeleton shown", frames=1)

        saved = out / "rig_saved.rig.json"
        ctx.item_input_value(SAVE_FIELD, str(saved))
        ctx.item_click("Save rig")
        settle(ctx, lambda: studio.state.rig_path is not None or studio.state.error is not None, "the rig to save")
        report["saved"] = {"path": str(saved), "rig_path": str(studio.state.rig_path), "error": studio.state.error}

        before = studio.state.rig
        ctx.item_click("Re-sample")
        ctx.mouse_move("//Viewport/##view")  # no tooltip in the progress picture
        report["resample"] = run_until_rigged(ctx, "the re-sampled prediction",
                                              capture_at=("orientation", "views", "sampling", "encoders",
                                                          "body joints", "other joints", "bones", "skinning"))
        report["second"] = rig_facts()
        report["second_is_new_rig"] = studio.state.rig is not before
        report["seed_after_resample"] = studio.prediction.seed

        ctx.item_input_value("Sampling steps", 50)
        kept, kept_revision, kept_info = studio.state.rig, studio.state.rig_revision, studio.state.rig_info
        ctx.item_click("Predict")
        report["busy_before_cancel"] = studio.prediction.busy
        ctx.item_click("Cancel")
        report["cancelled_during"] = studio.prediction.progress[0] if studio.prediction.busy else None
        report["cancel"] = run_until_rigged(ctx, "the cancelled prediction")
        report["after_cancel"] = {
            "same_rig": studio.state.rig is kept, "same_revision": studio.state.rig_revision == kept_revision,
            "same_info": studio.state.rig_info is kept_info, "status": studio.state.status,
            "error": studio.state.error, "steps": studio.prediction.steps, "busy": studio.prediction.busy,
        }

        # the overlay follows the pose: bake "walk" onto the predicted rig, play, pause
        rest_pixels = studio.viewport.overlay_pixels.copy()
        ctx.set_ref("//Motion")
        ctx.item_click("**/walk")
        motion = studio.motion
        wait_until(ctx, lambda: not motion.baking and motion.playback.clip is not None, "walk to bake")
        ctx.item_click("**/Play")
        play_through(ctx, motion.playback, PLAY_FRAMES)
        ctx.item_click("**/Pause")
        ctx.mouse_move("//Viewport/##view")
        settle(ctx, lambda: not motion.playback.playing, "the pause")
        vp = studio.viewport
        posed = vp.overlay_pixels.copy()
        sk = studio.document.overlay_skeleton()
        m = vp.pose_matrices.astype(np.float64)
        heads = np.einsum("jab,jb->ja", m[:, :3, :3], sk.positions.astype(np.float64)) + m[:, :3, 3]
        (ox, oy), (w, h) = vp.image_rect
        expected, _ = vp.controller.camera(max(1, round(w)), max(1, round(h))).project(heads)
        report["posed_overlay"] = {
            "pose_key": list(vp.pose_key) if vp.pose_key is not None else None, "clip_error": studio.state.error,
            "moved_px_median": float(np.median(np.linalg.norm(posed - rest_pixels, axis=1))),
            "max_error_px": float(np.abs(posed - (expected + (ox, oy))).max()),
        }
        testing.capture(ctx, str(out / "rig_window_playing.png"))

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=540.0)
    testing.run(test_function=scenario, runner_params=params)
    runs = [report[k] for k in ("predict", "resample") if k in report]
    report["worst_frame_ms_while_rigging"] = max((r["worst_frame_ms"] for r in runs), default=None)
    report["idle_median_frame_ms"] = report.get("idle", {}).get("median_frame_ms")
    (out / "rig.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))

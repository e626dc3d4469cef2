"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py and by
bench/studio_rig.py (the imgui test engine can run once per process).

    python tests/gui_scenarios/rig_timing.py OUT_DIR [SPLATS] [--runs N]

Opens SPLATS (default: the bundled demo character), clicks "Predict" in the Rig panel, then
"Re-sample" N - 1 times, and for each run measures the rigging wall time (from the click to the
rig in the document), every UI frame's own time meanwhile and how often the splats were
re-rendered; then clicks "Predict" and, once the rigger is in the middle of its work, "Cancel",
and measures how long the studio took to stop (the call of Cancel to the run being over).

The test engine keeps HelloImGui from idling while a test runs, so the scenario idles for it:
after each frame it waits as HelloImGui would (up to 1 / fps_idle seconds, the studio's rate
while rigging, or until the rigging process wakes the UI).

Writes OUT_DIR/rig_timing.json (what it saw) and prints one JSON line of figures; the
assertions live in the pytest test (none on timings).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
from imgui_bundle import hello_imgui
from imgui_bundle.immapp import testing

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import settle, with_watchdog  # noqa: E402

DEMO = REPO / "assets" / "demo" / "demo_character.ply"
RIG_TIMEOUT_S = 300.0  # the first run starts the rigging process and loads the models (shared, loaded cores)
CANCEL_AT = ("body joints", "other joints")  # cancel while one of these stages runs: the rigger is busy


def main(out: Path, splats: Path, runs: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {"splats_path": str(splats)}
    woken = threading.Event()
    job = studio.prediction.job
    wake_ui = job.wake
    job.wake = lambda: (woken.set(), wake_ui())
    cancel_calls: list[float] = []
    cancel = studio.prediction.cancel

    def timed_cancel() -> None:
        cancel_calls.append(time.perf_counter())
        cancel()

    studio.prediction.cancel = timed_cancel  # what the Cancel button calls

    def idle_frame(ctx) -> float:
        """One frame, then HelloImGui's idle wait; returns the frame's own time in ms."""
        start = time.perf_counter()
        ctx.yield_()
        frame = time.perf_counter() - start
        fps_idle = hello_imgui.get_runner_params().fps_idling.fps_idle
        if fps_idle > 0:
            woken.wait(max(0.0, 1.0 / fps_idle - frame))
        woken.clear()
        return frame * 1000.0

    def frames_until(ctx, done, what: str) -> dict:
        """Idle-paced frames until `done()`: their times, the stages seen, the splat renders."""
        frame_ms, stages, renders = [], [], studio.viewport.frames_rendered
        deadline = time.monotonic() + RIG_TIMEOUT_S
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what} (status: {studio.state.status!r}, error: "
                                   f"{studio.state.error!r})")
            frame_ms.append(idle_frame(ctx))
            stage = studio.prediction.progress[0]
            if studio.prediction.busy and (not stages or stages[-1] != stage):
                stages.append(stage)
        return {"frames": len(frame_ms), "worst_frame_ms": round(max(frame_ms, default=0.0), 1),
                "median_frame_ms": round(float(np.median(frame_ms)), 1) if frame_ms else 0.0,
                "stages_seen": stages, "splat_renders": studio.viewport.frames_rendered - renders}

    def rig_facts() -> dict:
        state = studio.state
        rig, info = state.rig, state.rig_info
        if rig is None:
            return {"rig": None, "error": state.error}
        original = state.document.original.means
        return {"rig": True, "joints": len(rig.skeleton), "body_joints": int(rig.skeleton.group_mask("body").sum()),
                "skin_points": len(rig.skin), "splats": len(original),
                "skin_points_are_original_means": bool(np.array_equal(rig.skin.points, original)),
                "weights_sum_to_1": bool(np.allclose(rig.skin.joint_weight.sum(axis=1), 1.0, atol=1e-4)),
                "seed": info.seed, "load_s": round(info.load_seconds, 3),
                "stage_s": {k: round(v, 3) for k, v in info.timings.items()}, "error": state.error}

    def timed_rig(ctx, button: str) -> dict:
        if studio.state.error is not None:
            raise RuntimeError(f"an error is shown before {button}: {studio.state.error}")
        revision = studio.state.rig_revision
        ctx.mouse_move("//Viewport/##view")  # no tooltip over the next button
        ctx.item_click(button)
        start = time.perf_counter()
        busy_after_click = studio.prediction.busy
        seen = frames_until(ctx, lambda: studio.state.rig_revision != revision or studio.state.error is not None,
                            f"the rig after {button}")
        return {"button": button, "busy_after_click": busy_after_click,
                "rig_s": round(time.perf_counter() - start, 3), **seen, **rig_facts()}

    def scenario(ctx) -> None:
        state = studio.state
        settle(ctx, lambda: state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        report["splats"] = len(state.document.gaussians)
        report["error_after_load"] = state.error
        ctx.set_ref("//Rig")
        report["runs"] = [timed_rig(ctx, "Predict" if i == 0 else "Re-sample") for i in range(runs)]

        kept, kept_revision, kept_info = state.rig, state.rig_revision, state.rig_info
        ctx.item_click("Predict")
        report["busy_before_cancel"] = studio.prediction.busy
        frames_until(ctx, lambda: studio.prediction.progress[0] in CANCEL_AT or not studio.prediction.busy,
                     "the rigger to be busy")
        report["cancelled_during"] = studio.prediction.progress[0] if studio.prediction.busy else None
        ctx.item_click("Cancel")
        seen = frames_until(ctx, lambda: not studio.prediction.busy, "the cancelled run to stop")
        stopped = time.perf_counter()
        report["cancel"] = {
            "latency_s": round(stopped - cancel_calls[-1], 3) if cancel_calls else None,
            "cancel_calls": len(cancel_calls), "worst_frame_ms": seen["worst_frame_ms"],
            "same_rig": state.rig is kept, "same_revision": state.rig_revision == kept_revision,
            "same_info": state.rig_info is kept_info, "status": state.status, "error": state.error,
            "busy": studio.prediction.busy,
        }

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=True), seconds=900.0)
    testing.run(test_function=scenario, runner_params=params)
    (out / "rig_timing.json").write_text(json.dumps(report, indent=1))
    runs_seen = report.get("runs", [])
    figures = {"splats": report.get("splats"), "rig_s": [r["rig_s"] for r in runs_seen],
               "load_s": [r.get("load_s") for r in runs_seen],
               "worst_frame_ms_while_rigging": max((r["worst_frame_ms"] for r in runs_seen), default=None),
               "median_frame_ms_while_rigging": [r["median_frame_ms"] for r in runs_seen],
               "splat_renders_while_rigging": [r["splat_renders"] for r in runs_seen],
               "cancel_latency_s": report.get("cancel", {}).get("latency_s"),
               "cancelled_during": report.get("cancelled_during")}
    print("rig_timing " + json.dumps(figures), flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("splats", type=Path, nargs="?", default=DEMO)
    parser.add_argument("--runs", type=int, default=2, help="Predict, then Re-sample RUNS - 1 times")
    args = parser.parse_args()
    main(args.out, args.splats, args.runs)

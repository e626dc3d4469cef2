"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/long_clip.py SPLATS.ply RIG.rig.json CLIP.bvh OUT_DIR

Starts the studio on SPLATS.ply, loads RIG.rig.json, adds the long CLIP.bvh to the clip library
and clicks it in the Motion panel: the clip must start playing while its spring bones are still
being simulated. Times frames before the click, every frame from the click to the first posed frame and on while
the rest is simulated, and frames while it plays once simulated; scrubs near its end and lets it
play across the loop.
Writes OUT_DIR/long_clip.json and prints its figures as one JSON line (no bounds asserted: a
loaded machine and llvmpipe only make them slower); the assertions live in the pytest test.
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
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import settle, wait_until, with_watchdog  # noqa: E402

NEAR_END = 10  # frames before the end to scrub to, to see the loop


def median_frame_ms(ctx, frames: int = 20) -> float:
    """Median time of the next `frames` frames, ms."""
    times = [time.perf_counter()]
    for _ in range(frames):
        ctx.yield_()
        times.append(time.perf_counter())
    return float(np.median(np.diff(times)) * 1e3)


def main(splats: Path, rig: Path, clip: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {}

    def scenario(ctx) -> None:
        settle(ctx, lambda: studio.state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        ctx.set_ref("//File")
        ctx.item_input_value("Rig", str(rig))
        ctx.item_click("Load rig")
        settle(ctx, lambda: studio.state.rig is not None or studio.state.error is not None, "the rig to load")
        report["error_after_rig"] = studio.state.error

        motion, pb, vp = studio.motion, studio.motion.playback, studio.viewport
        report["median_frame_ms_before"] = median_frame_ms(ctx)
        studio.files.add_clip(clip)  # what the BVH field's "Bake" or a dropped file does first
        ctx.set_ref("//Motion")
        ctx.yield_(2)
        clicked = time.perf_counter()
        ctx.item_click(f"**/{clip.stem}")
        frame_ms, last = [], time.perf_counter()

        def tick() -> None:
            nonlocal last
            now = time.perf_counter()
            frame_ms.append(1e3 * (now - last))
            last = now

        def posed() -> bool:
            tick()

            return vp.pose_key is not None or studio.state.error is not None

        wait_until(ctx, posed, "the clip's first frame")
        report["first_frame_s"] = time.perf_counter() - clicked
        report["first_frame_s_in_studio"] = motion.first_frame_s  # from the pick to the clip on the play head
        report["error"] = studio.state.error
        report["frames"] = pb.clip.frames if pb.clip is not None else None
        report["ready_at_first_frame"] = pb.clip.ready if pb.clip is not None else None
        report["playing_at_first_frame"] = pb.playing
        report["loading_after_first_frame"] = motion.loading
        report["baking_after_first_frame"] = motion.baking
        poses = set()

        def simulated() -> bool:
            tick()
            poses.add(vp.pose_key)
            return not motion.baking

        frame_ms.clear()
        wait_until(ctx, simulated, "the whole clip to be simulated", timeout=300.0)
        report["simulated_s"] = time.perf_counter() - clicked
        report["poses_while_simulating"] = len(poses)
        report["frames_while_simulating"] = len(frame_ms)
        report["worst_frame_ms_while_simulating"] = max(frame_ms, default=0.0)
        report["median_frame_ms_while_simulating"] = float(np.median(frame_ms)) if frame_ms else 0.0
        report["ready_after"] = pb.clip.ready
        report["status"] = studio.state.status

        report["median_frame_ms_playing_after"] = median_frame_ms(ctx)
        pb.seek(pb.clip.frames - NEAR_END)  # what dragging the Frame slider does
        start, previous, wrapped = pb.frame, pb.frame, False

        def looped() -> bool:
            nonlocal previous, wrapped
            wrapped = wrapped or pb.frame < previous
            previous = pb.frame
            return wrapped and pb.frame > 2

        wait_until(ctx, looped, "the play head to go round the loop")
        report["loop"] = {"from": start, "wrapped": wrapped, "now": pb.frame, "playing": pb.playing}

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=420.0)
    testing.run(test_function=scenario, runner_params=params)
    (out / "long_clip.json").write_text(json.dumps(report, indent=1))
    figures = {k: report.get(k) for k in ("first_frame_s", "first_frame_s_in_studio", "simulated_s", "frames",
                                          "median_frame_ms_before", "worst_frame_ms_while_simulating",
                                          "median_frame_ms_while_simulating", "median_frame_ms_playing_after")}
    print("long_clip figures", json.dumps(figures))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), Path(sys.argv[4]))

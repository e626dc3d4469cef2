"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/playback.py SPLATS.ply RIG.rig.json OUT_DIR

Starts the studio on SPLATS.ply, captures the rest pose, types RIG.rig.json into the File
panel's "Rig" field and clicks "Load rig", selects the bundled "walk" clip in the Motion panel,
waits for the bake, presses Play and lets frames run, captures, presses Pause (the frame must
stay put), then "Reset to rest" and captures again.
Writes OUT_DIR/playback.json and OUT_DIR/playback_{rest,playing,reset}.png (viewport) and
OUT_DIR/playback_window.png; the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from imgui_bundle.immapp import testing
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import grab_viewport, play_through, settle, with_watchdog  # noqa: E402

PLAY_FRAMES = 6  # clip frames to see the play head advance through


def main(splats: Path, rig: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {}

    def scenario(ctx) -> None:
        settle(ctx, lambda: studio.state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_rest.png")

        ctx.set_ref("//File")
        ctx.item_input_value("Rig", str(rig))  # Enter loads it too; the button must also work
        ctx.item_click("Load rig")
        settle(ctx, lambda: studio.state.rig is not None or studio.state.error is not None, "the rig to load")
        report["rig_joints"] = len(studio.state.rig.skeleton) if studio.state.rig is not None else None
        report["error_after_rig"] = studio.state.error

        ctx.set_ref("//Motion")
        ctx.item_click("**/walk")
        motion, pb = studio.motion, studio.motion.playback
        report["baking_seen"] = motion.baking  # the click started the bake, which is still running
        settle(ctx, lambda: not motion.baking and pb.clip is not None, "walk to bake")
        report["clip_frames"] = pb.clip.frames
        report["clip_name"] = pb.clip.path.stem
        report["error_after_bake"] = studio.state.error

        ctx.item_click("**/Play")
        report["frames_advanced"] = play_through(ctx, pb, PLAY_FRAMES)  # real time drives the play head
        report["playing"] = pb.playing
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_playing.png")
        testing.capture(ctx, str(out / "playback_window.png"))

        ctx.item_click("**/Pause")
        paused_at = pb.frame
        ctx.yield_(10)  # playing, ten frames would have moved the play head
        report["frame_change_while_paused"] = pb.frame - paused_at

        ctx.item_click("**/Reset to rest")
        settle(ctx, lambda: pb.at_rest and studio.viewport.pose_key is None, "the rest pose")
        report["at_rest"] = pb.at_rest
        report["pose_key_after_reset"] = studio.viewport.pose_key
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_reset.png")

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=240.0)
    testing.run(test_function=scenario, runner_params=params)
    (out / "playback.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))

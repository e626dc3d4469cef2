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
import time
from pathlib import Path

from imgui_bundle.immapp import testing
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.open_file import grab_viewport, wait_until  # noqa: E402


def main(splats: Path, rig: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {}

    def scenario(ctx) -> None:
        wait_until(ctx, lambda: studio.state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        ctx.yield_(3)
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_rest.png")

        ctx.set_ref("//File")
        ctx.item_input_value("Rig", str(rig))  # Enter loads it too; the button must also work
        ctx.item_click("Load rig")
        ctx.yield_(2)
        report["rig_joints"] = len(studio.state.rig.skeleton) if studio.state.rig is not None else None
        report["error_after_rig"] = studio.state.error

        ctx.set_ref("//Motion")
        ctx.item_click("**/walk")
        ctx.yield_()
        report["baking_seen"] = studio.baker.busy
        wait_until(ctx, lambda: not studio.baker.busy and studio.playback.clip is not None, "walk to bake")
        ctx.yield_(2)
        report["clip_frames"] = studio.playback.clip.frames
        report["clip_name"] = studio.playback.clip.path.stem
        report["error_after_bake"] = studio.state.error

        ctx.item_click("**/Play")
        pb = studio.playback
        advanced, last = 0, pb.frame
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # real time drives the play head
            ctx.yield_()
            advanced += (pb.frame - last) % pb.clip.frames  # (the clip loops: about 1.1 s of walk)
            last = pb.frame
        report["frames_advanced"] = advanced
        report["playing"] = studio.playback.playing
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_playing.png")
        testing.capture(ctx, str(out / "playback_window.png"))

        ctx.item_click("**/Pause")
        paused_at = studio.playback.frame
        time.sleep(0.2)
        ctx.yield_(10)
        report["frame_change_while_paused"] = studio.playback.frame - paused_at

        ctx.item_click("**/Reset to rest")
        ctx.yield_(2)
        report["at_rest"] = studio.playback.at_rest
        report["pose_key_after_reset"] = studio.viewport.pose_key
        Image.fromarray(grab_viewport(ctx, studio)).save(out / "playback_reset.png")

    testing.run(test_function=scenario, runner_params=build_runner_params(studio, ini_disable=True, idling=False))
    (out / "playback.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))

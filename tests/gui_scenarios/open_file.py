"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/open_file.py GOOD.ply BAD.ply OUT_DIR

Drives the real studio window: File > Open... (which, with no native dialog, focuses the
typed-path field), types GOOD.ply, clicks Open, waits
for the load, reads the viewport framebuffer back, captures the window, turns the document
+90° about X, orbits, zooms and pans in the viewport, presses F, then opens BAD.ply with Enter and dismisses the error popup.
Writes OUT_DIR/open_file.json (what it saw), OUT_DIR/open_file_viewport.png and
OUT_DIR/open_file_window.png; the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from imgui_bundle import imgui
from imgui_bundle.immapp import testing
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
import app.viewport as viewport_module  # noqa: E402
from app.panels import ERROR_POPUP  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import grab_viewport, settle, wait_until, with_watchdog  # noqa: E402


def main(good: Path, bad: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio()
    report: dict = {}

    def loaded() -> bool:
        return studio.state.document is not None and not studio.opener.busy and studio.viewport.has_splats

    def scenario(ctx) -> None:
        # no native dialog under Xvfb: File > Open... focuses the typed-path field instead
        ctx.menu_click("//##MainMenuBar/File/Open...")
        settle(ctx, lambda: not studio.opener.focus_path_input and imgui.get_io().want_text_input,
               "the path field to take the keyboard", frames=1)
        ctx.key_chars(str(good))  # typed, no Enter: the Open button does the opening
        wait_until(ctx, lambda: studio.opener.typed_path == str(good), "the typed path")
        report["typed_after_menu"] = studio.opener.typed_path
        ctx.set_ref("//File")
        ctx.item_click("Open")
        settle(ctx, loaded, f"{good} to load")
        doc = studio.state.document
        report.update(source=str(doc.source), splats=len(doc.gaussians), status=studio.state.status)
        pixels = grab_viewport(ctx, studio)
        Image.fromarray(pixels).save(out / "open_file_viewport.png")
        report["viewport_size"] = list(pixels.shape[:2])
        testing.capture(ctx, str(out / "open_file_window.png"))

        ctx.set_ref("//View")
        revision = studio.state.revision
        ctx.item_click("+90##X")
        settle(ctx, lambda: studio.state.revision != revision, "the turned splats")
        report["orientation_after_x90"] = studio.state.document.orientation.round(6).tolist()

        full_size = studio.viewport.size
        rendered = studio.viewport.frames_rendered
        ctx.yield_(10)  # ten frames with nothing changing
        report["renders_while_idle"] = studio.viewport.frames_rendered - rendered

        cam = studio.viewport.controller
        start = dict(yaw=cam.yaw, distance=cam.distance, target=cam.target.copy())
        ctx.mouse_move("//Viewport/##view")
        settle_s = viewport_module.SETTLE_SECONDS
        viewport_module.SETTLE_SECONDS = 30.0  # a slow frame on a loaded machine must not count as settled
        ctx.mouse_drag_with_delta((60.0, 0.0))
        report["yaw_change"] = studio.viewport.controller.yaw - start["yaw"]
        report["size_while_moving_vs_full"] = [list(studio.viewport.size), list(full_size)]
        viewport_module.SETTLE_SECONDS = settle_s
        ctx.mouse_wheel_y(2.0)
        wait_until(ctx, lambda: studio.viewport.controller.distance != start["distance"], "the wheel to zoom")
        report["zoom_ratio"] = studio.viewport.controller.distance / start["distance"]
        ctx.mouse_drag_with_delta((40.0, 0.0), imgui.MouseButton_.right)
        report["pan_shift"] = float(np.linalg.norm(studio.viewport.controller.target - start["target"]))
        ctx.key_press(imgui.Key.f)
        # once SETTLE_SECONDS pass with the camera still, the view renders at full resolution again
        wait_until(ctx, lambda: studio.viewport.size == full_size, "the view to settle at full resolution")
        report["size_after_settling"] = list(studio.viewport.size)
        framed = studio.viewport.controller
        report["after_frame_key"] = dict(yaw=framed.yaw, distance_ratio=framed.distance / start["distance"],
                                         target_shift=float(np.linalg.norm(framed.target - start["target"])))

        ctx.set_ref("//File")
        ctx.item_input_value("Path", str(bad))  # types and presses Enter, which opens too
        settle(ctx, lambda: studio.state.error is not None, f"{bad} to fail")
        report["error"] = studio.state.error
        report["popup_shown"] = ctx.item_exists(f"//{ERROR_POPUP}/OK")
        ctx.item_click(f"//{ERROR_POPUP}/OK")
        settle(ctx, lambda: studio.state.error is None, "the error popup to close")
        report["error_after_ok"] = studio.state.error
        report["source_after_error"] = str(studio.state.document.source)
        report["splats_after_error"] = len(studio.state.document.gaussians)

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=240.0)
    testing.run(test_function=scenario, runner_params=params)
    (out / "open_file.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))

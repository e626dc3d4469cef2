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
import time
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

LOAD_TIMEOUT_S = 20.0


def wait_until(ctx, condition, what: str) -> None:
    """Let frames run until `condition()` holds (loads finish on a worker thread, in real time)."""
    deadline = time.monotonic() + LOAD_TIMEOUT_S
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        ctx.yield_()


def grab_viewport(ctx, studio: Studio) -> np.ndarray:
    studio.viewport.request_capture()
    ctx.yield_(2)
    return studio.viewport.captured


def main(good: Path, bad: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio()
    report: dict = {}

    def loaded() -> bool:
        return studio.state.document is not None and not studio.loader.busy and studio.viewport.has_splats

    def scenario(ctx) -> None:
        # no native dialog under Xvfb: File > Open... focuses the typed-path field instead
        ctx.menu_click("//##MainMenuBar/File/Open...")
        ctx.yield_(2)
        ctx.key_chars(str(good))  # typed, no Enter: the Open button does the opening
        report["typed_after_menu"] = studio.typed_path
        ctx.set_ref("//File")
        ctx.item_click("Open")
        wait_until(ctx, loaded, f"{good} to load")
        ctx.yield_(3)
        doc = studio.state.document
        report.update(source=str(doc.source), splats=len(doc.gaussians), status=studio.state.status)
        pixels = grab_viewport(ctx, studio)
        Image.fromarray(pixels).save(out / "open_file_viewport.png")
        report["viewport_size"] = list(pixels.shape[:2])
        testing.capture(ctx, str(out / "open_file_window.png"))

        ctx.set_ref("//View")
        ctx.item_click("+90##X")
        ctx.yield_(2)
        report["orientation_after_x90"] = studio.state.document.orientation.round(6).tolist()

        full_size = studio.viewport.size
        rendered = studio.viewport.frames_rendered
        ctx.yield_(10)
        report["renders_while_idle"] = studio.viewport.frames_rendered - rendered

        cam = studio.viewport.controller
        start = dict(yaw=cam.yaw, distance=cam.distance, target=cam.target.copy())
        ctx.mouse_move("//Viewport/##view")
        settle = viewport_module.SETTLE_SECONDS
        viewport_module.SETTLE_SECONDS = 30.0  # a slow frame on a loaded machine must not count as settled
        ctx.mouse_drag_with_delta((60.0, 0.0))
        report["yaw_change"] = studio.viewport.controller.yaw - start["yaw"]
        report["size_while_moving_vs_full"] = [list(studio.viewport.size), list(full_size)]
        viewport_module.SETTLE_SECONDS = settle
        ctx.mouse_wheel_y(2.0)
        ctx.yield_()
        report["zoom_ratio"] = studio.viewport.controller.distance / start["distance"]
        ctx.mouse_drag_with_delta((40.0, 0.0), imgui.MouseButton_.right)
        report["pan_shift"] = float(np.linalg.norm(studio.viewport.controller.target - start["target"]))
        ctx.key_press(imgui.Key.f)
        ctx.yield_()
        time.sleep(0.3)  # past SETTLE_SECONDS: the next frame is full resolution again
        ctx.yield_(2)
        report["size_after_settling"] = list(studio.viewport.size)
        framed = studio.viewport.controller
        report["after_frame_key"] = dict(yaw=framed.yaw, distance_ratio=framed.distance / start["distance"],
                                         target_shift=float(np.linalg.norm(framed.target - start["target"])))

        ctx.set_ref("//File")
        ctx.item_input_value("Path", str(bad))  # types and presses Enter, which opens too
        wait_until(ctx, lambda: studio.state.error is not None, f"{bad} to fail")
        ctx.yield_(2)
        report["error"] = studio.state.error
        report["popup_shown"] = ctx.item_exists(f"//{ERROR_POPUP}/OK")
        ctx.item_click(f"//{ERROR_POPUP}/OK")
        ctx.yield_(2)
        report["error_after_ok"] = studio.state.error
        report["source_after_error"] = str(studio.state.document.source)
        report["splats_after_error"] = len(studio.state.document.gaussians)

    testing.run(test_function=scenario, runner_params=build_runner_params(studio, ini_disable=True, idling=False))
    (out / "open_file.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))

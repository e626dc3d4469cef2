"""One GUI scenario, run in its own process under Xvfb by tests/test_gui.py (the imgui test
engine can run once per process).

    python tests/gui_scenarios/rig_density.py SPLATS OUT_DIR

Starts the studio on SPLATS, clicks "Predict" in the Rig panel and waits for the rig, drags the
"Density" slider low, then high (each drag re-decodes the cached samples on every frame it
moves), presses Ctrl+Z twice (one drag, one undo step), then clicks "Re-sample hair" and waits
for the new hair. Writes OUT_DIR/rig_density.json (what it saw: joint counts by group, the
re-decoding times, the skeletons before and after as joint keys) and prints one JSON line of
figures; the assertions live in the pytest test.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from imgui_bundle import imgui
from imgui_bundle.immapp import testing

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from app.main import build_runner_params  # noqa: E402
from app.studio import Studio  # noqa: E402
from tests.gui_scenarios.waits import settle, wait_until, with_watchdog  # noqa: E402

RIG_TIMEOUT_S = 240.0  # the first prediction starts the rigging process and loads the models
DRAG_TO = {"low": 0.1, "high": 0.9}  # where each drag of the slider ends (its range is 0..1)


def main(splats: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    studio = Studio(splats)
    report: dict = {}
    redecode_ms: list[float] = []
    set_density = studio.prediction.set_density

    def timed_set_density(*args, **kwargs) -> None:  # what the slider calls, every frame it moves
        set_density(*args, **kwargs)
        if studio.prediction.redecode_ms is not None:
            redecode_ms.append(studio.prediction.redecode_ms)

    studio.prediction.set_density = timed_set_density

    def facts() -> dict:
        sk = studio.state.rig.skeleton
        return {"joints": len(sk), **{g: sk.groups.count(g) for g in ("body", "hair", "cloth", "accessory")},
                "density": studio.prediction.density.overall, "undo_label": studio.document.undo_label(),
                "error": studio.state.error}

    def joint_keys(sk) -> dict:
        """name -> [position bytes as hex, group, parent name]: compared bit for bit by the test."""
        parents = [None if p < 0 else sk.names[p] for p in sk.parents]
        return {n: [sk.positions[i].tobytes().hex(), sk.groups[i], parents[i]] for i, n in enumerate(sk.names)}

    def wait_for_rig(ctx, revision: int, what: str) -> None:
        wait_until(ctx, lambda: not studio.prediction.busy and (studio.state.rig_revision != revision
                                                                or studio.state.error is not None), what, RIG_TIMEOUT_S)
        ctx.yield_(2)

    def drag_density(ctx, to: float) -> None:
        """Drag the slider's grab from where it is to `to`, one continuous drag."""
        rect = ctx.item_info("Density").rect_full
        width = rect.get_width() - 2 * imgui.get_style().frame_padding.x
        ctx.item_drag_with_delta("Density", (width * (to - studio.prediction.density.overall), 0.0))
        ctx.yield_(2)

    def scenario(ctx) -> None:
        state = studio.state
        settle(ctx, lambda: state.document is not None and studio.viewport.has_splats, f"{splats} to load")
        ctx.set_ref("//Rig")
        revision = state.rig_revision
        ctx.item_click("Predict")
        wait_for_rig(ctx, revision, "the predicted rig")
        report["predicted"] = facts()
        report["samples"] = state.rig_info is not None and state.rig_info.samples is not None
        predicted = state.rig.skeleton

        for name, to in DRAG_TO.items():
            changes = len(redecode_ms)
            drag_density(ctx, to)
            report[name] = {**facts(), "changes": len(redecode_ms) - changes}
            report[f"{name}_skeleton"] = state.rig.skeleton
        ctx.mouse_move("//Viewport/##view")
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        ctx.yield_(2)
        report["undo_once"] = {**facts(), "is_low_skeleton": state.rig.skeleton is report["low_skeleton"]}
        ctx.key_press(imgui.Key.mod_ctrl | imgui.Key.z)
        ctx.yield_(2)
        report["undo_twice"] = {**facts(), "is_predicted": state.rig.skeleton is predicted}

        ctx.set_ref("//Rig")
        before = state.rig.skeleton
        revision = state.rig_revision
        start = time.perf_counter()
        ctx.item_click("Re-sample hair")
        report["busy_after_resample_click"] = studio.prediction.busy
        wait_for_rig(ctx, revision, "the re-sampled hair")
        report["resampled"] = {**facts(), "seconds": round(time.perf_counter() - start, 2),
                               "seed": state.rig_info.seed}
        report["before_resample"], report["after_resample"] = joint_keys(before), joint_keys(state.rig.skeleton)

    params = with_watchdog(build_runner_params(studio, ini_disable=True, idling=False), seconds=600.0)
    try:
        testing.run(test_function=scenario, runner_params=params)
    finally:
        report = {k: v for k, v in report.items() if not k.endswith("_skeleton")}
        report["redecode_ms"] = [round(ms, 1) for ms in redecode_ms]
        (out / "rig_density.json").write_text(json.dumps(report, indent=1))
    figures = {"splats": len(studio.state.document.gaussians) if studio.state.document else None,
               "redecode_ms_median": sorted(redecode_ms)[len(redecode_ms) // 2] if redecode_ms else None,
               "redecode_ms_max": max(redecode_ms, default=None), "changes": len(redecode_ms),
               **{k: report.get(k, {}).get("joints") for k in ("predicted", "low", "high")}}
    print("rig_density " + json.dumps(figures), flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))

"""The studio window driven by imgui's test engine under Xvfb, one scenario per process
(tests/gui_scenarios/). Screenshots land in test-artifacts/."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from drive_core.gaussians import Gaussians
from drive_core.io import save_gaussians

pytestmark = pytest.mark.gui

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = REPO / "test-artifacts"
SCREENSHOTS = REPO / "out" / "screenshots"
SCENARIOS = REPO / "tests" / "gui_scenarios"
SPLAT_COLOR = np.array([1.0, 0.55, 0.1])  # orange, far from the viewport's dark grey
BACKGROUND_RGB = np.array([0.11, 0.11, 0.13]) * 255  # app.viewport.BACKGROUND


def orange_blob(n: int = 3000, seed: int = 0) -> Gaussians:
    """Opaque orange splats filling an upright ellipsoid about the origin."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p *= (rng.uniform(0.0, 1.0, size=(n, 1)) ** (1 / 3)) / np.linalg.norm(p, axis=1, keepdims=True)
    p[:, 1] *= 1.6
    return Gaussians.from_activated(
        p, np.full((n, 3), 0.06), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.full(n, 0.95),
        colors=np.tile(SPLAT_COLOR, (n, 1)),
    )


def run_scenario(name: str, *args: str, timeout: float = 300.0, home: Path | None = None) -> subprocess.CompletedProcess:
    """Run tests/gui_scenarios/NAME.py under Xvfb. home: the folder for the studio's preferences
    and recovery copies (default: a fresh one, never the user's)."""
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        pytest.skip("xvfb-run is not on PATH (apt-get install xvfb xauth)")
    cmd = [xvfb, "-a", "-s", "-screen 0 1280x720x24", sys.executable, str(SCENARIOS / f"{name}.py"), *args]
    # preferences, layout and recovery copies go to a fresh folder, never the user's
    home = home or Path(tempfile.mkdtemp(prefix=f"drive-studio-{name}-"))
    env = dict(os.environ, PYTHONPATH=str(REPO), DRIVE_STUDIO_CONFIG_DIR=str(home / "config"),
               DRIVE_STUDIO_STATE_DIR=str(home / "state"), OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)
    assert proc.returncode == 0, f"scenario {name} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    return proc


@pytest.mark.timeout(330)  # the scenario's own limit, and then some
def test_open_typed_path_renders_and_keeps_document_on_error(tmp_path):
    good, bad = tmp_path / "blob.ply", tmp_path / "broken.ply"
    save_gaussians(good, orange_blob())
    bad.write_bytes(b"ply\nthis is not a PLY header\n")
    out = ARTIFACTS / "gui"
    for stale in ("open_file.json", "open_file_viewport.png", "open_file_window.png"):
        (out / stale).unlink(missing_ok=True)

    run_scenario("open_file", str(good), str(bad), str(out))
    report = json.loads((out / "open_file.json").read_text())

    # (a) File > Open... focused the typed-path field, and the typed path was opened with every splat
    assert report["typed_after_menu"] == str(good)
    assert report["source"] == str(good)
    assert report["splats"] == 3000
    # (b) the viewport shows the splats: many non-background pixels, and the splats' colour
    from PIL import Image

    pixels = np.asarray(Image.open(out / "open_file_viewport.png")).astype(np.float64)
    h, w = report["viewport_size"]
    assert pixels.shape == (h, w, 3) and h > 100 and w > 100
    off_background = np.abs(pixels - BACKGROUND_RGB).max(axis=2) > 30
    assert off_background.mean() > 0.05, f"only {off_background.mean():.1%} of the view differs from the background"
    near_splat = np.abs(pixels - SPLAT_COLOR * 255).max(axis=2) < 40
    assert near_splat.mean() > 0.02, f"the splat colour covers only {near_splat.mean():.1%} of the view"
    assert (out / "open_file_window.png").stat().st_size > 10_000
    # orientation button: +90° about X, kept as the document's cumulative matrix
    np.testing.assert_allclose(report["orientation_after_x90"],
                               [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], atol=1e-6)
    # mouse over the viewport: left drag orbits, the wheel zooms, right drag pans, F re-frames
    assert report["renders_while_idle"] == 0  # a still view is not re-rendered
    assert report["yaw_change"] < -0.1
    moving, full = report["size_while_moving_vs_full"]
    assert moving[0] == pytest.approx(full[0] / 2, abs=1) and moving[1] == pytest.approx(full[1] / 2, abs=1)
    assert report["size_after_settling"] == full
    assert 0.5 < report["zoom_ratio"] < 0.95
    assert report["pan_shift"] > 0.01
    assert report["after_frame_key"] == pytest.approx({"yaw": 0.0, "distance_ratio": 1.0, "target_shift": 0.0}, abs=1e-9)
    # a broken file: error popup shown, dismissed, and the good document is still open
    assert "broken.ply" in report["error"]
    assert report["popup_shown"]
    assert report["error_after_ok"] is None
    assert report["source_after_error"] == str(good) and report["splats_after_error"] == 3000


@pytest.mark.timeout(330)  # the scenario's own limit, and then some
def test_motion_playback_plays_pauses_and_resets_to_rest(tmp_path):
    from PIL import Image

    from rigged_fixtures import write_rigged_character

    files = write_rigged_character(tmp_path)
    out = ARTIFACTS / "gui"
    names = ("playback.json", "playback_rest.png", "playback_playing.png", "playback_reset.png", "playback_window.png")
    for stale in names:
        (out / stale).unlink(missing_ok=True)

    run_scenario("playback", str(files.splats), str(files.splat_rig), str(out))
    report = json.loads((out / "playback.json").read_text())

    assert report["rig_joints"] == len(files.character.skeleton) and report["error_after_rig"] is None
    assert report["baking_seen"]  # baked on the worker: the UI kept drawing meanwhile
    assert report["clip_name"] == "walk" and report["clip_frames"] > 10 and report["error_after_bake"] is None
    assert report["playing"] and report["frames_advanced"] >= 3
    assert report["frame_change_while_paused"] == 0
    assert report["at_rest"] and report["pose_key_after_reset"] is None

    rest, playing, reset = (np.asarray(Image.open(out / f"playback_{n}.png")).astype(np.float64)
                            for n in ("rest", "playing", "reset"))
    assert rest.shape == playing.shape == reset.shape
    moved = np.abs(playing - rest).max(axis=2) > 30
    assert moved.mean() > 0.01, f"only {moved.mean():.2%} of the view changed while playing"
    off = np.abs(reset - rest).max(axis=2) > 20
    assert np.abs(reset - rest).mean() < 1.0 and off.mean() < 0.005, "reset did not return to the rest pose"


@pytest.mark.timeout(630)  # the scenario's own limit, and then some
def test_rig_panel_predicts_resamples_cancels_and_draws_the_skeleton(tmp_path):
    from PIL import Image

    from drive_core.data.synthetic import generate_character
    from drive_core.rig import read_rig

    splats = tmp_path / "character.ply"
    save_gaussians(splats, generate_character(11, n_splats=3000).gaussians)
    out = ARTIFACTS / "gui"
    names = ("rig.json", "rig_window.png", "rig_window_xray_off.png", "rig_window_progress.png",
             "rig_window_playing.png", "rig_saved.rig.json", "rig_saved.rig.npz")
    for stale in names:
        (out / stale).unlink(missing_ok=True)

    run_scenario("rig", str(splats), str(out), timeout=600.0)
    report = json.loads((out / "rig.json").read_text())

    # Predict ran on the worker while the UI kept drawing, through every stage
    assert report["busy_after_click"] and report["predict"]["frames"] >= 3
    from drive_core.rigging.rigger import STAGES

    seen = [s for s in report["predict"]["stages_seen"] if s in STAGES]  # fast stages may finish between frames
    assert len(set(seen)) >= 3 and seen == sorted(seen, key=STAGES.index)  # the panel followed them in order
    assert report["worst_frame_ms_while_rigging"] > 0  # measured (no bound asserted: llvmpipe, shared cores)
    for run in ("first", "second"):
        facts = report[run]
        assert facts["rig"] and facts["error"] is None, facts
        assert facts["body_joints"] == 25 and facts["body_named_j_bip"]
        assert facts["skin_points"] == facts["splats"] == 3000 and facts["skin_points_are_original_means"]
        assert facts["weights_sum_to_1"] and facts["joint_index_in_range"]
        assert set(facts["timings"]) == {"orientation", "views", "sampling", "encoders", "body joints",
                                         "other joints", "bones", "skinning"}
    # the overlay drew every joint with X-ray on, fewer with it off; the window shows it
    assert report["overlay"]["joints_drawn"] == report["first"]["joints"]
    assert not report["xray_off"]["xray"] and report["xray_off"]["joints_drawn"] < report["first"]["joints"]
    assert not report["show_skeleton_after_toggle"]
    window = np.asarray(Image.open(out / "rig_window.png").convert("RGB")).astype(np.float64)
    body_blue = np.abs(window - np.array([40, 120, 255])).max(axis=2) < 12  # GROUP_COLORS["body"]
    assert body_blue.sum() > 200, "no body-coloured skeleton in the window capture"
    assert (out / "rig_window_progress.png").stat().st_size > 10_000
    # Save rig wrote a rig that skins the file's splats
    assert report["saved"]["error"] is None and report["saved"]["rig_path"] == report["saved"]["path"]
    saved = read_rig(report["saved"]["path"])
    assert len(saved.skeleton) == report["first"]["joints"] and len(saved.skin) == 3000
    # Re-sample: the next seed, a new rig
    assert report["seed_after_resample"] == 1 and report["second"]["seed"] == 1
    assert report["second_is_new_rig"] and report["second"]["rig_revision"] == report["first"]["rig_revision"] + 1
    # Cancel: the run stopped and the rig, its revision and its report are unchanged
    assert report["busy_before_cancel"]
    after = report["after_cancel"]
    assert after == {**after, "same_rig": True, "same_revision": True, "same_info": True, "error": None,
                     "busy": False, "steps": 50}
    assert after["status"] == "Rigging cancelled"
    # during playback the overlay's joints follow the skinning matrices (head = M_j · head_rest)
    posed = report["posed_overlay"]
    assert posed["pose_key"] is not None and posed["clip_error"] is None
    assert posed["moved_px_median"] > 1.0 and posed["max_error_px"] < 0.5


@pytest.mark.timeout(1080)  # the scenario's own limit, and then some
def test_edit_select_drag_undo_play_and_export_the_demo():
    """The demo character rigged by the shipped models, a joint picked in the viewport, moved with
    the Inspector and the gizmo (each one undo step, Ctrl+Z puts it back exactly), the weights heat
    map, the walk played, and a 1-second MP4 exported from the Export window."""
    from drive_core.io.video import read_video_frames

    out = ARTIFACTS / "gui"
    for stale in ("edit.json", "edit_export.mp4"):
        (out / stale).unlink(missing_ok=True)
    proc = run_scenario("edit", str(out), str(SCREENSHOTS), timeout=1050.0)
    report = json.loads((out / "edit.json").read_text())
    figures = next(line[line.index("{"):] for line in proc.stdout.splitlines() if "worst_frame_ms_while_rigging" in line)
    print(figures)  # {"worst_frame_ms_while_rigging": ..., "playback_fps": ...} (llvmpipe: no bound asserted)

    assert report["rig"]["error"] is None and report["rig"]["joints"] >= 25
    assert report["rig"]["frames"] >= 3 and report["rig"]["worst_frame_ms"] > 0  # the UI drew while rigging
    assert report["selected_name"] == "J_Bip_L_LowerArm"  # picked by clicking its projection
    drag = report["inspector_drag"]
    assert drag["moved_m"] > 0.02 and drag["moved_in_view_x"] > 0.02 and not drag["dragging_after"]
    assert drag["undo_label"] == "Move J_Bip_L_LowerArm" and drag["skin_stale"]
    assert report["inspector_undo"]["exactly_back"] and report["inspector_undo"]["redo_label"] == drag["undo_label"]
    assert report["gizmo_hovered"] and report["gizmo_drag"]["moved_m"] > 0.02
    assert report["gizmo_drag"]["undo_label"] == "Move J_Bip_L_LowerArm" and not report["gizmo_drag"]["dragging_after"]
    assert report["gizmo_undo"]["exactly_back"]
    assert report["heat_map_shown"]
    play = report["playback"]
    assert play["playing"] and play["distinct_poses"] >= 3 and play["clip_seconds_advanced"] > 0.5 and play["fps"] > 0
    export = report["export"]
    assert report["export_busy_after_click"] and export["error"] is None, export
    frames = read_video_frames(export["path"])
    assert abs(len(frames) - export["fps"]) <= 1, f"{len(frames)} frames for 1 s at {export['fps']} fps"
    assert frames[0].shape == (export["size"][1], export["size"][0], 3)
    assert max(f.max() for f in frames) > 100  # the character, not a black clip
    for name in ("edit_window_selected", "outliner", "inspector", "edit_weights_heat_map", "motion", "export",
                 "edit_window_final", "rig_panel"):
        assert (SCREENSHOTS / f"{name}.png").stat().st_size > 2_000, name


@pytest.mark.timeout(830)  # the scenario's own limit, and then some
def test_outliner_edits_projects_and_recovery_across_two_runs(tmp_path):
    """First run: Outliner search, select, rename, Edit > Undo (labelled), Ctrl+Y and Ctrl+Shift+Z,
    drag-and-drop reparent, Add child, the Delete key, Select mirror, a spring setting, Save project
    as; an unsaved move, then quit. Second run: the recovery copy is offered and brings the move
    back; the project whose source moved asks for it and opens from the new place."""
    from app.preferences import Preferences
    from rigged_fixtures import write_rigged_character

    files = write_rigged_character(tmp_path)
    out, home = tmp_path / "out", tmp_path / "home"
    run_scenario("project", "edit", str(files.splats), str(files.splat_rig), str(out), timeout=400.0, home=home)
    edit = json.loads((out / "project_edit.json").read_text())
    assert not edit["recovery_offered_at_start"]
    assert edit["filter"] == {"text": "Hair1", "shows_hair": True, "hides_head": True}
    assert edit["selected_by_click"] and edit["renaming"] and edit["rename"]["renamed"]
    assert edit["rename"]["undo_label"] == "Rename J_Sec_Hair1_02 to Hair_Front_02"
    assert edit["undo_from_menu"] and edit["redo_ctrl_y"] and edit["redo_ctrl_shift_z"]
    assert edit["reparent"]["after"] == "J_Bip_C_Neck" != edit["reparent"]["before"]
    assert edit["reparent"]["skin_stale"] and not edit["reskin"]["stale_after"], edit["reskin"]
    assert edit["reskin"]["skin_revision_moved"] and edit["reskin"]["status"].startswith("Updated the skin weights")
    assert edit["add_child"]["joints"] == edit["add_child"]["was"] + 1
    assert edit["add_child"]["selected"].startswith("J_Bip_C_Head")
    assert edit["delete_key"] == {"joints": edit["add_child"]["was"], "selected": "J_Bip_C_Head"}
    assert edit["mirror_selected"] == "J_Bip_R_UpperArm"
    assert edit["spring"] == {"stiffness": 2.5, "undo_label": "Spring settings of J_Sec_Hair1_01"}
    assert edit["saved"]["exists"] and edit["saved"]["project_path"] == edit["saved"]["path"]
    assert not edit["saved"]["modified"] and edit["unsaved_move"]["modified"]
    assert edit["recovery_after_exit"] != "None"
    prefs = json.loads((home / "config" / "preferences.json").read_text())
    assert prefs["recent_files"] == [str(files.splats.resolve())] == edit["recent_files"]
    assert prefs["recent_projects"] == [edit["saved"]["path"]]
    assert Preferences(**prefs).recent_files == prefs["recent_files"]

    run_scenario("project", "recover", str(files.splats), str(files.splat_rig), str(out), timeout=400.0, home=home)
    recover = json.loads((out / "project_recover.json").read_text())
    assert recover["offered"] == edit["recovery_after_exit"] and recover["modal_shown"]
    got = recover["recovered"]
    np.testing.assert_allclose(got["position"], edit["unsaved_move"]["position"], atol=1e-6)
    assert got["project_path"] == edit["saved"]["path"] and got["modified"] and got["renamed_kept"]
    assert recover["locate_asked"] and recover["located"]["locate_closed"] and recover["located"]["error"] is None
    assert recover["located"]["source"].endswith("char_moved.ply")
    moved = np.array(edit["unsaved_move"]["position"]) - recover["located"]["saved_position"]
    np.testing.assert_allclose(moved, [0.0, 0.05, 0.0], atol=1e-5)  # the saved project: before the move
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    for png in out.glob("project_*.png"):
        shutil.copy(png, SCREENSHOTS / png.name)


@pytest.mark.timeout(480)  # the scenario's own limit, and then some
def test_a_long_clip_plays_while_its_springs_are_simulated_and_loops(tmp_path):
    """The 30 s shared Boxing clip typed into the Motion panel plays before its spring bones are
    all simulated, keeps drawing meanwhile, and loops once simulated; prints the figures."""
    from conftest import shared_file
    from rigged_fixtures import write_rigged_character

    clip = shared_file("bvh", "assimp_Boxing_Toes.bvh")
    files = write_rigged_character(tmp_path)
    out = ARTIFACTS / "gui"
    (out / "long_clip.json").unlink(missing_ok=True)
    proc = run_scenario("long_clip", str(files.splats), str(files.splat_rig), str(clip), str(out), timeout=450.0)
    report = json.loads((out / "long_clip.json").read_text())
    print(next(line[line.index("long_clip figures"):] for line in proc.stdout.splitlines() if "long_clip figures" in line))

    assert report["error_after_rig"] is None and report["error"] is None
    assert report["frames"] == 3069  # the file's frames, at its own 100 fps
    assert report["playing_at_first_frame"] and report["ready_at_first_frame"] < report["frames"]
    assert not report["loading_after_first_frame"] and report["baking_after_first_frame"]  # playing while simulated
    assert report["poses_while_simulating"] >= 3 and report["frames_while_simulating"] >= 3  # it played meanwhile
    assert report["ready_after"] == report["frames"]
    assert report["loop"]["wrapped"] and report["loop"]["playing"]


@pytest.mark.slow  # rigs the 40k-splat demo twice with the shipped models, then cancels a third run
@pytest.mark.timeout(930)  # the scenario's own limit, and then some
def test_rigging_the_demo_in_the_studio_arrives_and_cancel_keeps_the_document():
    """Predict and Re-sample rig the demo in the rigging process while the UI idles; Cancel in
    the middle of the rigger's work stops it and leaves the rig as it was. The timings are
    printed, not asserted (bench/studio_rig.py compares them with `drive rig`)."""
    out = ARTIFACTS / "gui"
    (out / "rig_timing.json").unlink(missing_ok=True)
    proc = run_scenario("rig_timing", str(out), timeout=900.0)
    report = json.loads((out / "rig_timing.json").read_text())
    print(next(line for line in proc.stdout.splitlines() if "rig_timing {" in line))

    assert report["splats"] == 40_000 and report["error_after_load"] is None
    from drive_core.rigging.rigger import STAGES

    for seed, run in enumerate(report["runs"]):
        assert run["busy_after_click"] and run["rig"] and run["error"] is None, run
        assert run["seed"] == seed and run["body_joints"] == 25 and run["joints"] > 25
        assert run["skin_points"] == run["splats"] == 40_000 and run["skin_points_are_original_means"]
        assert run["weights_sum_to_1"] and set(run["stage_s"]) == set(STAGES)
        seen = [s for s in run["stages_seen"] if s in STAGES]  # fast stages may finish between frames
        assert len(set(seen)) >= 3 and seen == sorted(seen, key=STAGES.index)
        assert run["splat_renders"] == 0  # nothing in view changed while rigging: the splats were not re-rendered
    assert report["runs"][0]["load_s"] > 0 and report["runs"][1]["load_s"] == 0  # the models load once
    cancel = report["cancel"]
    assert report["busy_before_cancel"] and report["cancelled_during"] in ("body joints", "other joints")
    assert cancel == {**cancel, "cancel_calls": 1, "same_rig": True, "same_revision": True, "same_info": True,
                      "status": "Rigging cancelled", "error": None, "busy": False}


@pytest.mark.slow  # rigs a small character with the shipped models twice (Predict, Re-sample hair): ~1.5 min
@pytest.mark.timeout(630)  # the scenario's own limit, and then some
def test_the_density_slider_redecodes_undoes_and_resampling_hair_keeps_the_rest(tmp_path):
    """Dragging the Rig panel's Density slider low then high re-decodes the predicted rig's
    samples (fewer, then more secondary joints), Ctrl+Z undoes one whole drag at a time, and
    Re-sample hair leaves every other joint bit-identical. The re-decoding times are printed."""
    from drive_core.data.synthetic import generate_character

    splats = tmp_path / "character.ply"
    save_gaussians(splats, generate_character(11, n_splats=3000).gaussians)
    out = ARTIFACTS / "gui"
    (out / "rig_density.json").unlink(missing_ok=True)
    proc = run_scenario("rig_density", str(splats), str(out), timeout=600.0)
    report = json.loads((out / "rig_density.json").read_text())
    print(next(line for line in proc.stdout.splitlines() if "rig_density {" in line))

    predicted, low, high = report["predicted"], report["low"], report["high"]
    assert report["samples"] and predicted["error"] is None and predicted["body"] == 25
    assert predicted["density"] == 0.5 and low["density"] < 0.3 and high["density"] > 0.7
    secondary = {k: report[k]["joints"] - 25 for k in ("predicted", "low", "high")}
    assert secondary["low"] < secondary["predicted"] < secondary["high"]  # monotone in density
    assert low["body"] == high["body"] == 25 and low["changes"] >= 1 and high["changes"] >= 1
    assert low["undo_label"] == high["undo_label"] == "Secondary density"
    # one drag is one undo step: Ctrl+Z brings back the skeleton before it, then the prediction
    assert report["undo_once"]["is_low_skeleton"] and report["undo_once"]["density"] == low["density"]
    assert report["undo_twice"]["is_predicted"] and report["undo_twice"]["density"] == 0.5
    assert report["undo_twice"]["joints"] == predicted["joints"]
    # Re-sample hair: new hair, every other joint exactly as it was (position bits, group, parent)
    resampled = report["resampled"]
    assert report["busy_after_resample_click"] and resampled["error"] is None
    assert resampled["undo_label"] == "Re-sample hair (seed 1)" and resampled["seed"] == 1
    before, after = report["before_resample"], report["after_resample"]
    kept = {n: v for n, v in before.items() if v[1] != "hair"}
    assert kept and all(after.get(n) == v for n, v in kept.items())
    assert {n for n, v in after.items() if v[1] != "hair"} == set(kept)
    assert len(report["redecode_ms"]) >= 2 and all(ms > 0 for ms in report["redecode_ms"])

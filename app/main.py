"""`drive-studio [FILE] [--rig R.rig.json]`: the viewer window (HelloImGui + moderngl).

Headless smoke run / documentation screenshot:
    xvfb-run -a -s "-screen 0 1280x720x24" .venv/bin/python -m app.main FILE --frames 30 --screenshot out.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from imgui_bundle import hello_imgui, imgui

from app.preferences import layout_path
from app.studio import Studio
from drive_core.atomic import exit_on_sigterm

WINDOW_SIZE = (1280, 720)
SIDE_PANEL_RATIO = 0.22  # of the window width
RIGHT_PANEL_RATIO = 0.28  # of what the side panel leaves
TIMELINE_RATIO = 0.30  # the Motion panel under the viewport, of the middle column's height

def _dockable(label: str, space: str, gui, call_begin_end: bool = True) -> hello_imgui.DockableWindow:
    w = hello_imgui.DockableWindow()
    w.label, w.dock_space_name, w.gui_function, w.call_begin_end = label, space, gui, call_begin_end
    return w


def _split(initial: str, new: str, direction, ratio: float) -> hello_imgui.DockingSplit:
    s = hello_imgui.DockingSplit()
    s.initial_dock, s.new_dock, s.direction, s.ratio = initial, new, direction, ratio
    return s


def build_runner_params(studio: Studio, window_size: tuple[int, int] = WINDOW_SIZE, ini_disable: bool = False,
                        idling: bool = True) -> hello_imgui.RunnerParams:
    """HelloImGui parameters for `studio`: GLFW + an OpenGL 4.3 core context (moderngl's compute
    shaders need it), a full-window dock space with the viewport and a side panel.

    ini_disable: don't read or write the layout file (tests, screenshots); otherwise it lives in the
    user config folder (app/preferences.py).
    idling: let HelloImGui lower the frame rate while nothing happens."""
    rp = hello_imgui.RunnerParams()
    rp.app_window_params.window_title = "DRiVE Studio"
    rp.app_window_params.window_geometry.size = window_size
    rp.platform_backend_type = hello_imgui.PlatformBackendType.glfw
    rp.renderer_backend_type = hello_imgui.RendererBackendType.open_gl3
    gl = hello_imgui.OpenGlOptions()
    gl.major_version, gl.minor_version, gl.use_core_profile, gl.glsl_version = 4, 3, True, "430"
    # no multisampled window (HelloImGui's default): imgui anti-aliases its own shapes, and on
    # llvmpipe the samples took half of a 1600 x 900 UI frame (58 ms against 31 ms without)
    gl.anti_aliasing_samples = 0
    rp.renderer_backend_options.open_gl_options = gl
    rp.fps_idling.enable_idling = idling
    rp.ini_disable = ini_disable
    rp.ini_folder_type = hello_imgui.IniFolderType.absolute_path
    rp.ini_filename = str(layout_path())  # the user config folder (DRIVE_STUDIO_CONFIG_DIR), never the cwd
    if not ini_disable:
        try:
            layout_path().parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            rp.ini_disable = True  # an unwritable config folder: the default layout every time

    rp.callbacks.post_init = studio.post_init
    rp.callbacks.before_exit = studio.before_exit
    rp.callbacks.pre_new_frame = studio.pre_new_frame
    rp.callbacks.show_gui = studio.show_gui
    views = studio.views()
    rp.callbacks.show_menus = views["menus"]
    rp.callbacks.show_status = views["status"]

    win = rp.imgui_window_params
    win.default_imgui_window_type = hello_imgui.DefaultImGuiWindowType.provide_full_screen_dock_space
    win.show_menu_bar = True
    win.show_menu_app = False
    win.show_menu_view = False  # panels.main_menus draws it after "File"
    win.show_status_bar = True
    # left: File over the Outliner over View; right: Rig over the Inspector over Stats; the
    # Motion panel (clips and transport) under the viewport, as a timeline
    rp.docking_params.docking_splits = [
        _split("MainDockSpace", "SidePanel", imgui.Dir.left, SIDE_PANEL_RATIO),
        _split("SidePanel", "ViewPanel", imgui.Dir.down, 0.24),
        _split("SidePanel", "OutlinerPanel", imgui.Dir.down, 0.62),
        _split("MainDockSpace", "RightPanel", imgui.Dir.right, RIGHT_PANEL_RATIO),
        _split("RightPanel", "StatsPanel", imgui.Dir.down, 0.22),
        _split("RightPanel", "InspectorPanel", imgui.Dir.down, 0.40),
        _split("MainDockSpace", "MotionPanel", imgui.Dir.down, TIMELINE_RATIO),
    ]
    rp.docking_params.dockable_windows = [
        _dockable("Viewport", "MainDockSpace", views["Viewport"], call_begin_end=False),
        _dockable("File", "SidePanel", views["File"]),
        _dockable("Outliner", "OutlinerPanel", views["Outliner"]),
        _dockable("View", "ViewPanel", views["View"]),
        _dockable("Rig", "RightPanel", views["Rig"]),
        _dockable("Inspector", "InspectorPanel", views["Inspector"]),
        _dockable("Stats", "StatsPanel", views["Stats"]),
        _dockable("Motion", "MotionPanel", views["Motion"]),
    ]
    return rp


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="drive-studio", description="View and rig 3D Gaussian Splatting characters.")
    parser.add_argument("file", nargs="?", type=Path, help="splat file to open (.ply, .splat, or a mesh); "
                        "default: the bundled demo character, if installed")
    parser.add_argument("--rig", type=Path, metavar="R.rig.json", help="rig skinning FILE's splats (enables the Motion panel)")
    parser.add_argument("--auto-rig", action="store_true", help="predict a rig for FILE once it has opened (without --rig)")
    parser.add_argument("--play", type=Path, metavar="CLIP.bvh", help="bake this clip onto the rig and play it once there is one")
    parser.add_argument("--sort", choices=("gpu", "cpu"), default="gpu", help="depth sort (default: gpu)")
    parser.add_argument("--frames", type=int, metavar="N",
                        help="quit after N frames once loading is done, printing the frame rate (no idling, no layout file)")
    parser.add_argument("--orbit", type=float, default=0.0, metavar="PX",
                        help="with --frames: turn the camera by a PX-pixel drag every frame (the moving view's frame rate)")
    parser.add_argument("--screenshot", type=Path, metavar="PNG", help="save the final window to PNG (implies --frames 30)")
    parser.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), default=WINDOW_SIZE, help="window size")
    args = parser.parse_args(argv)
    if args.screenshot is not None and args.frames is None:
        args.frames = 30
    if args.frames is not None and args.frames < 1:
        parser.error("--frames must be at least 1")
    return args


def _report(studio: Studio) -> str:
    """One line about a --frames run: frame rate and median stage timings."""
    parts = []
    if studio.settled_span is not None and studio.settled_frames > 1:
        seconds = studio.settled_span[1] - studio.settled_span[0]
        parts.append(f"{studio.settled_frames - 1} frames in {seconds:.2f} s = {(studio.settled_frames - 1) / seconds:.1f} fps")
    doc = studio.state.document
    parts.append(f"{len(doc.gaussians):,} splats" if doc else "no document")
    if studio.last_timings is not None:
        parts.append(", ".join(f"{k} {v:.1f} ms" for k, v in studio.last_timings.items()))
    parts.append(f"status: {studio.state.status}")
    return "; ".join(parts)


def main(argv: list[str] | None = None) -> int:
    exit_on_sigterm()  # SIGTERM cleans up (temporary files, the rigging process) as Ctrl-C does
    args = parse_args(argv)
    smoke = args.frames is not None
    studio = Studio(args.file, sort=args.sort, exit_after_frames=args.frames, initial_rig=args.rig,
                    persist=not smoke, auto_rig=args.auto_rig, autoplay=args.play,
                    orbit_px=args.orbit)
    if studio.initial_path is None and studio.opener.demo_path is not None:
        studio.initial_path = studio.opener.demo_path
    hello_imgui.run(build_runner_params(studio, tuple(args.size), ini_disable=smoke, idling=not smoke))
    if smoke:
        print(_report(studio))
    if args.screenshot is not None:
        from PIL import Image

        args.screenshot.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(hello_imgui.final_app_window_screenshot()).save(args.screenshot)
        print(f"screenshot: {args.screenshot}")
    return 1 if studio.state.error is not None and smoke else 0


if __name__ == "__main__":
    sys.exit(main())

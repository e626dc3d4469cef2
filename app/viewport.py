"""The 3D view: splats rendered into an RGBA8 framebuffer texture shown in an imgui window,
with an orbit camera driven by the mouse.

Must be used on the thread that owns the GL context (imgui's main thread).
"""

from __future__ import annotations

import statistics
import time
from collections import deque

import moderngl
import numpy as np
from imgui_bundle import imgui

from drive_core.gaussians import Gaussians
from drive_core.render.camera import OrbitController
from drive_core.render.splat_renderer import FrameTimings, SplatRenderer

BACKGROUND = (0.11, 0.11, 0.13, 1.0)  # rgba, the view's clear colour
TIMING_WINDOW = 60  # frames in the rolling medians
MOTION_SCALE = 0.5  # resolution factor while the camera moves (a quarter of the pixels to fill)
SETTLE_SECONDS = 0.25  # after the last camera change, render at full resolution again


class TimingHistory:
    """Rolling medians of the last `TIMING_WINDOW` measured frames."""

    def __init__(self):
        self._frames: deque[FrameTimings] = deque(maxlen=TIMING_WINDOW)

    def add(self, t: FrameTimings) -> None:
        self._frames.append(t)

    def clear(self) -> None:
        self._frames.clear()

    def __len__(self) -> int:
        return len(self._frames)

    def median(self, field: str) -> float:
        """Median of one FrameTimings field ("prepare_ms", "sort_ms", "draw_ms", "total_ms")."""
        if not self._frames:
            return float("nan")
        return statistics.median(getattr(t, field) for t in self._frames)

    @property
    def last_visible(self) -> int:
        return self._frames[-1].visible if self._frames else -1


class Viewport:
    """Owns the renderer, the framebuffer it draws into and the camera.

    size: (width, height) of the framebuffer in pixels (follows the window's content area).
    """

    def __init__(self, ctx: moderngl.Context, sort: str = "gpu"):
        self.ctx = ctx
        self.renderer = SplatRenderer(ctx, sort=sort)
        self.controller = OrbitController(target=np.zeros(3))
        self.timings = TimingHistory()
        self.size = (0, 0)
        self._texture: moderngl.Texture | None = None
        self._fbo: moderngl.Framebuffer | None = None
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._capture_requested = False
        self.captured: np.ndarray | None = None
        self._rendered_key: tuple | None = None  # what the texture shows; unchanged -> no re-render
        self._last_motion = -1e9
        self.motion_scale = MOTION_SCALE
        self.always_render = False  # re-render every frame even when nothing changed (frame-rate runs)
        self.frames_rendered = 0
        self._skin: tuple[np.ndarray, np.ndarray] | None = None  # (joint_index, joint_weight) to bind
        self._skin_bound = False
        self.pose_key: tuple | None = None  # which pose the renderer holds; None: rest (unskinned)

    # ------------------------------------------------------------------ data
    @property
    def has_splats(self) -> bool:
        return self._bounds is not None

    @property
    def sort_mode(self) -> str:
        return self.renderer.sort_mode

    @sort_mode.setter
    def sort_mode(self, mode: str) -> None:
        self.renderer.sort_mode = mode
        self.timings.clear()

    def set_gaussians(self, g: Gaussians) -> None:
        """Upload `g` (non-empty) and frame the camera on it."""
        self.renderer.set_gaussians(g)  # drops any skin binding: the caller sets the skin again
        self._bounds = g.bounds()
        self._skin, self._skin_bound, self.pose_key = None, False, None
        self.timings.clear()
        self._rendered_key = None
        self.frame()

    def set_skin(self, joint_index: np.ndarray | None, joint_weight: np.ndarray | None = None) -> None:
        """The top-4 skin of the uploaded splats (None: no rig); shows the rest pose until `set_pose`."""
        self._skin = None if joint_index is None else (joint_index, joint_weight)
        self._skin_bound = False
        self.set_pose(None, None)

    def set_pose(self, key: tuple | None, matrices: np.ndarray | None) -> None:
        """Show the pose `key` with skinning `matrices` (J, 4, 4); key None or no skin: the rest
        pose (skinning off). Does nothing while `key` is what the renderer already holds."""
        if matrices is None or self._skin is None:
            key = None
        if key == self.pose_key and (key is not None or not self._skin_bound):
            return
        if key is None:
            self.renderer.clear_skin()
            self._skin_bound = False
        else:
            if not self._skin_bound:
                self.renderer.set_skin(*self._skin)
                self._skin_bound = True
            self.renderer.set_bone_matrices(matrices)
        self.pose_key = key

    def frame(self) -> None:
        """Point the camera at the splats' bounding box, from the front (+Z), whole in view."""
        if self._bounds is not None:
            self.controller = OrbitController.framing(*self._bounds, fov_y=self.controller.fov_y)

    # ------------------------------------------------------------------ frame
    def draw(self, measure: bool) -> None:
        """Inside an imgui window: handle the mouse, render at the content area's size when the
        view changed (at `motion_scale` of it while the camera moves), and show the image.

        measure: time the render stages (adds GPU syncs) into `timings`."""
        avail = imgui.get_content_region_avail()
        w_logical, h_logical = max(avail.x, 1.0), max(avail.y, 1.0)
        origin = imgui.get_cursor_screen_pos()
        imgui.invisible_button(
            "##view", (w_logical, h_logical),
            imgui.ButtonFlags_.mouse_button_left | imgui.ButtonFlags_.mouse_button_right
            | imgui.ButtonFlags_.mouse_button_middle,
        )
        if self._handle_mouse():
            self._last_motion = time.perf_counter()
        moving = time.perf_counter() - self._last_motion < SETTLE_SECONDS
        scale = imgui.get_io().display_framebuffer_scale
        factor = self.motion_scale if moving else 1.0
        self._resize(max(1, int(w_logical * scale.x * factor)), max(1, int(h_logical * scale.y * factor)))
        key = (self.size, self.controller.camera(*self.size).view.tobytes(), self.renderer.sort_mode, self.pose_key)
        if key != self._rendered_key or self._capture_requested or self.always_render:
            self._render(measure)
            self._rendered_key = key
        far = (origin.x + w_logical, origin.y + h_logical)
        # GL textures start at the bottom row: flip v so the image shows upright
        imgui.get_window_draw_list().add_image(imgui.ImTextureRef(self._texture.glo), origin, far, (0, 1), (1, 0))

    def _resize(self, width: int, height: int) -> None:
        if (width, height) == self.size:
            return
        self._release_target()
        self._texture = self.ctx.texture((width, height), 4, dtype="f1")
        self._fbo = self.ctx.framebuffer(color_attachments=[self._texture])
        self.size = (width, height)

    def _render(self, measure: bool) -> None:
        """Draw into our framebuffer, then give imgui back the default one and its viewport."""
        screen_viewport = self.ctx.viewport
        self._fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        self._fbo.clear(*BACKGROUND)
        if self.has_splats:
            timings = self.renderer.render(self.controller.camera(*self.size), measure=measure)
            self.frames_rendered += 1
            if measure:
                self.timings.add(timings)
        if self._capture_requested:
            self.captured = self.read_pixels()
            self._capture_requested = False
        self.ctx.screen.use()
        self.ctx.viewport = screen_viewport

    def _handle_mouse(self) -> bool:
        """Left-drag orbits; right-, middle- or shift+left-drag pans; the wheel zooms.
        Returns whether the camera moved."""
        io = imgui.get_io()
        moved = False
        if imgui.is_item_active():
            dx, dy = io.mouse_delta.x, io.mouse_delta.y
            panning = imgui.is_mouse_down(imgui.MouseButton_.right) or imgui.is_mouse_down(imgui.MouseButton_.middle) \
                or (imgui.is_mouse_down(imgui.MouseButton_.left) and io.key_shift)
            if dx or dy:
                moved = True
                if panning:
                    self.controller.pan(dx, dy, max(int(imgui.get_item_rect_size().y), 1))
                else:
                    self.controller.orbit(dx, dy)
        if imgui.is_item_hovered() and io.mouse_wheel:
            moved = True
            self.controller.zoom(io.mouse_wheel)
        return moved

    # ------------------------------------------------------------------ read back
    def request_capture(self) -> None:
        """Read the next rendered frame back into `captured` (for tests and screenshots)."""
        self._capture_requested = True

    def read_pixels(self) -> np.ndarray:
        """(H, W, 3) uint8 of the framebuffer, row 0 at the top."""
        w, h = self.size
        data = self._fbo.read(components=3, dtype="f1")
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    # ------------------------------------------------------------------ cleanup
    def _release_target(self) -> None:
        if self._fbo is not None:
            self._fbo.release()
            self._texture.release()
        self._fbo = self._texture = None

    def release(self) -> None:
        self._release_target()
        self.renderer.release()

"""The 3D view: splats rendered into an RGBA8 framebuffer texture shown in an imgui window,
with an orbit camera driven by the mouse, and the rig's skeleton drawn over it.

Must be used on the thread that owns the GL context (imgui's main thread).

Skeleton overlay (`draw_skeleton`): joints as filled circles and bones as lines, coloured by
group, drawn with the window's imgui draw list at the joints' projections through the current
camera; during playback the joint heads follow the skinning matrices (M_j · head_rest). With
X-ray off, what lies behind the splats is hidden: the renderer keeps no depth buffer (splats
are blended, not depth-tested), so the occluding surface is estimated on the CPU from up to
OCCLUSION_POINTS opaque splat means (skinned like the splats when posed), projected into a
grid of OCCLUSION_CELL-pixel cells, each keeping the nearest depth (a 3x3 min filter closes
the gaps between sparse splats). A joint, or a piece of a bone, is hidden when it lies more
than OCCLUSION_TOLERANCE of the scene's size behind that surface. Joints inside a character's
body are therefore hidden with X-ray off, as a mesh editor hides bones inside a mesh.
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
from drive_core.render.overlay import GROUP_COLORS
from drive_core.render.splat_renderer import FrameTimings, SplatRenderer

BACKGROUND = (0.11, 0.11, 0.13, 1.0)  # rgba, the view's clear colour
TIMING_WINDOW = 60  # frames in the rolling medians
MOTION_SCALE = 0.5  # resolution factor while the camera moves (a quarter of the pixels to fill)
SETTLE_SECONDS = 0.25  # after the last camera change, render at full resolution again
#: While the camera or the pose moves, the splat budget (SplatRenderer.render(budget=)) is
#: steered so a whole UI frame takes about LOD_FRAME_MS (16 fps): the splats get what the rest of
#: the last frame (the panels, the window's composite and swap: about 30 ms at 1600 x 900 on
#: llvmpipe) left of it, at least LOD_MIN_RENDER_MS, at the splats per millisecond the last
#: render drew (`steered_budget`), within [LOD_MIN_SPLATS, all of them]; the first moving frame
#: starts at a quarter (at least LOD_MIN_SPLATS * 2). Once still, every splat is drawn again.
LOD_FRAME_MS = 62.0
LOD_MIN_RENDER_MS = 8.0
LOD_MIN_SPLATS = 5_000
JOINT_RADIUS = 4.0  # overlay, logical pixels
BONE_WIDTH = 2.5
OUTLINE = (12, 12, 16, 200)  # rgba drawn under bones and around joints, for contrast on any splat colour
OCCLUSION_POINTS = 8000  # opaque splat means that stand for the surface when X-ray is off
OCCLUSION_MIN_OPACITY = 0.5
OCCLUSION_CELL = 8.0  # logical pixels per cell of the surface depth grid
OCCLUSION_TOLERANCE = 0.01  # of the scene's bounding-box diagonal
BONE_PIECES = 8  # a bone is hidden piece by piece with X-ray off
SELECTED_COLOR = (255, 235, 60)  # rgb of the selected joint's ring
CLICK_SLOP_PX = 4.0  # a press released within this distance is a click (a pick), not an orbit


def steered_budget(budget: int, render_ms: float, rest_ms: float, count: int) -> int:
    """The next moving frame's splat budget, after a render of `budget` of `count` splats that
    took render_ms while the rest of the frame took rest_ms (see LOD_FRAME_MS)."""
    share = max(LOD_MIN_RENDER_MS, LOD_FRAME_MS - rest_ms)
    return int(min(count, max(LOD_MIN_SPLATS, budget * share / max(render_ms, 1.0))))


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
    stats_shown_frame: the last imgui frame the Stats panel showed the timings (they are measured
    only while it does).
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
        self._last_pose_change = -1e9
        self.motion_scale = MOTION_SCALE
        self.lod_budget: int | None = None  # splats drawn in the last moving frame; None: all
        self._frame_start: float | None = None  # when the last frame drew the view
        self._moving_render_ms: float | None = None  # the last frame's moving render; None: it drew none
        self._rest_ms = 0.0  # the last moving frame's time outside the splat render
        self.auto_orbit_px = 0.0  # frame-rate runs: orbit by this drag every frame
        self.always_render = False  # re-render every frame even when nothing changed (frame-rate runs)
        self.frames_rendered = 0
        self.stats_shown_frame = -1
        self._skin: tuple[np.ndarray, np.ndarray] | None = None  # (joint_index, joint_weight) to bind
        self._skin_bound = False
        self.pose_key: tuple | None = None  # which pose the renderer holds; None: rest (unskinned)
        self.pose_matrices: np.ndarray | None = None  # (J, 4, 4) of that pose; None at rest
        self.image_rect: tuple[tuple[float, float], tuple[float, float]] | None = None  # screen origin, size
        self._occluder_index: np.ndarray | None = None  # splats standing for the surface (X-ray off)
        self._occluder_means: np.ndarray | None = None
        self._occlusion_serial = 0
        self._occlusion: tuple | None = None  # (key, depth grid)
        self.overlay_stats = {"joints": 0, "joints_drawn": 0, "bone_pieces_drawn": 0}
        self.overlay_pixels: np.ndarray | None = None  # (J, 2) screen positions of the last overlay's joints
        self.overlay_positions: np.ndarray | None = None  # (J, 3) the joints drawn last, posed, in the splats' frame
        self.clicked: tuple[float, float] | None = None  # a left click this frame, pixels relative to the image
        self._press: tuple[float, float] | None = None
        self._view_active = False  # the view's button was held last frame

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
        self._skin, self._skin_bound, self.pose_key, self.pose_matrices = None, False, None, None
        self.timings.clear()
        self._rendered_key = None
        opaque = np.flatnonzero(g.opacities >= OCCLUSION_MIN_OPACITY)
        if len(opaque) == 0:
            opaque = np.arange(len(g))
        if len(opaque) > OCCLUSION_POINTS:
            opaque = np.sort(np.random.default_rng(0).choice(opaque, OCCLUSION_POINTS, replace=False))
        self._occluder_index, self._occluder_means = opaque, g.means[opaque].astype(np.float64)
        self._occlusion_serial += 1
        self.frame()

    def show_variant(self, g: Gaussians) -> None:
        """Show another version of the uploaded splats (same count and order: recoloured for a
        heat map, shrunk to points), keeping the camera, the skin and the pose."""
        self.renderer.set_gaussians(g)  # drops the skin binding: the next set_pose binds it again
        self._skin_bound, self.pose_key = False, ("re-upload",)
        self._rendered_key = None

    def recolor(self, sh: np.ndarray) -> None:
        """New colours (SH coefficients of the uploaded count and degree) for the splats shown,
        keeping their geometry, the camera, the skin and the pose."""
        self.renderer.set_colors(sh)
        self._rendered_key = None

    def set_skin(self, joint_index: np.ndarray | None, joint_weight: np.ndarray | None = None) -> None:
        """The top-4 skin of the uploaded splats (None: no rig); shows the rest pose until `set_pose`."""
        self._skin = None if joint_index is None else (joint_index, joint_weight)
        self._skin_bound = False
        self._occlusion_serial += 1
        self.set_pose(None, None)

    def set_pose(self, key: tuple | None, matrices: np.ndarray | None) -> None:
        """Show the pose `key` with skinning `matrices` (J, 4, 4); key None or no skin: the rest
        pose (skinning off). Does nothing while `key` is what the renderer already holds."""
        if matrices is None or self._skin is None:
            key = None
        self.pose_matrices = None if key is None else matrices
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
            self._last_pose_change = time.perf_counter()  # a playing clip: draw the steered subset
        self.pose_key = key

    def frame(self) -> None:
        """Point the camera at the splats' bounding box, from the front (+Z), whole in view."""
        if self._bounds is not None:
            self.controller = OrbitController.framing(*self._bounds, fov_y=self.controller.fov_y)

    def camera_dict(self) -> dict:
        """The view as a project keeps it."""
        c = self.controller
        return {"target": [float(v) for v in c.target], "distance": float(c.distance), "yaw": float(c.yaw),
                "pitch": float(c.pitch)}

    def restore_camera(self, camera: dict) -> None:
        """A view from `camera_dict`; a malformed one frames the splats instead."""
        c = self.controller
        try:
            c.target = np.asarray(camera["target"], dtype=np.float64).reshape(3)
            c.distance, c.yaw, c.pitch = float(camera["distance"]), float(camera["yaw"]), float(camera["pitch"])
        except (KeyError, TypeError, ValueError):
            self.frame()

    # ------------------------------------------------------------------ frame
    def draw(self, measure: bool, interactive: bool = True) -> None:
        """Inside an imgui window: handle the mouse, render at the content area's size when the
        view changed (at `motion_scale` of it while the camera moves), and show the image.

        measure: time the render stages (adds GPU syncs) into `timings`.
        interactive: False leaves the mouse to something drawn over the view (the gizmo).
        A left press released without moving sets `clicked` for this frame."""
        avail = imgui.get_content_region_avail()
        w_logical, h_logical = max(avail.x, 1.0), max(avail.y, 1.0)
        origin = imgui.get_cursor_screen_pos()
        self.clicked = None
        if interactive or self._view_active:  # (an orbit started elsewhere goes on over the gizmo)
            imgui.invisible_button(
                "##view", (w_logical, h_logical),
                imgui.ButtonFlags_.mouse_button_left | imgui.ButtonFlags_.mouse_button_right
                | imgui.ButtonFlags_.mouse_button_middle,
            )
            self._view_active = imgui.is_item_active()
            self._detect_click((origin.x, origin.y))
            if self._handle_mouse():
                self._last_motion = time.perf_counter()
        else:
            # no item at all: imgui counts even a disabled item as hovered, and ImGuizmo will
            # not start a drag while any item was hovered in this frame or the last
            imgui.dummy((w_logical, h_logical))
            self._press, self._view_active = None, False
        now = time.perf_counter()
        if self._frame_start is not None and self._moving_render_ms is not None:
            self._rest_ms = max(0.0, 1e3 * (now - self._frame_start) - self._moving_render_ms)
        self._frame_start, self._moving_render_ms = now, None
        if self.auto_orbit_px:
            self.controller.orbit(self.auto_orbit_px, 0.0)
            self._last_motion = now
        moving = now - self._last_motion < SETTLE_SECONDS
        animating = now - self._last_pose_change < SETTLE_SECONDS
        scale = imgui.get_io().display_framebuffer_scale
        factor = self.motion_scale if moving else 1.0
        self._resize(max(1, int(w_logical * scale.x * factor)), max(1, int(h_logical * scale.y * factor)))
        lod = (moving or animating) and not self._capture_requested
        key = (self.size, self.controller.camera(*self.size).view.tobytes(), self.renderer.sort_mode, self.pose_key,
               lod)
        if key != self._rendered_key or self._capture_requested or self.always_render:
            self._render(measure, lod)
            self._rendered_key = key
        far = (origin.x + w_logical, origin.y + h_logical)
        self.image_rect = ((origin.x, origin.y), (w_logical, h_logical))
        # GL textures start at the bottom row: flip v so the image shows upright
        imgui.get_window_draw_list().add_image(imgui.ImTextureRef(self._texture.glo), origin, far, (0, 1), (1, 0))

    # ------------------------------------------------------------------ skeleton overlay
    def draw_skeleton(self, positions: np.ndarray, parents: np.ndarray, groups: tuple[str, ...],
                      xray: bool = True, selected: int | None = None) -> None:
        """Right after `draw`, in the same window: the skeleton over the image. positions: (J, 3)
        rest joint heads in the frame of the uploaded splats; moved by `pose_matrices` when posed.
        xray: draw everything; off: hide what lies behind the splats (see the module notes).
        selected: a joint drawn larger with a ring (always, even behind the splats)."""
        if self.image_rect is None or len(positions) == 0:
            return
        (ox, oy), (w, h) = self.image_rect
        heads = np.asarray(positions, dtype=np.float64)
        if self.pose_matrices is not None and len(self.pose_matrices) == len(heads):
            m = np.asarray(self.pose_matrices, dtype=np.float64)
            heads = np.einsum("jab,jb->ja", m[:, :3, :3], heads) + m[:, :3, 3]
        cam = self.controller.camera(max(1, round(w)), max(1, round(h)))
        parents = np.asarray(parents)
        child = np.flatnonzero(parents >= 0)
        t = np.linspace(0.0, 1.0, BONE_PIECES + 1)
        # bone samples (B, P + 1, 3), all projected at once with the joints
        samples = heads[parents[child]][:, None] + t[None, :, None] * (heads[child] - heads[parents[child]])[:, None]
        pix, depth = cam.project(np.concatenate([heads, samples.reshape(-1, 3)]))
        pix += (ox, oy)
        front = depth > cam.near
        shown = front.copy()
        if not xray:
            shown &= ~self._occluded(cam, pix - (ox, oy), depth, (w, h))
        j = len(heads)
        joint_pix, joint_shown = pix[:j], shown[:j]
        self.overlay_pixels = joint_pix.copy()
        self.overlay_positions = heads.copy()
        bone_pix = pix[j:].reshape(len(child), BONE_PIECES + 1, 2)
        bone_front = front[j:].reshape(len(child), BONE_PIECES + 1)
        mid_shown = shown[j:].reshape(len(child), BONE_PIECES + 1)
        # a piece shows when both its ends are in front of the camera and both are unoccluded
        piece_shown = bone_front[:, :-1] & bone_front[:, 1:] & mid_shown[:, :-1] & mid_shown[:, 1:]
        dl = imgui.get_window_draw_list()
        outline = imgui.IM_COL32(*OUTLINE)
        colors = {g: imgui.IM_COL32(*c, 255) for g, c in GROUP_COLORS.items()}
        pieces = 0
        for width, color_of in ((BONE_WIDTH + 2.0, lambda g: outline), (BONE_WIDTH, lambda g: colors[g])):
            for b, c in enumerate(child):
                color = color_of(groups[c])
                if piece_shown[b].all():  # the common case: one line
                    dl.add_line(tuple(bone_pix[b, 0]), tuple(bone_pix[b, -1]), color, width)
                    pieces += BONE_PIECES
                    continue
                for k in np.flatnonzero(piece_shown[b]):
                    dl.add_line(tuple(bone_pix[b, k]), tuple(bone_pix[b, k + 1]), color, width)
                    pieces += 1
        for i in np.flatnonzero(joint_shown):
            center = tuple(joint_pix[i])
            dl.add_circle_filled(center, JOINT_RADIUS + 1.5, outline)
            dl.add_circle_filled(center, JOINT_RADIUS, colors[groups[i]])
        if selected is not None and 0 <= selected < j and front[selected]:
            center = tuple(joint_pix[selected])
            dl.add_circle_filled(center, JOINT_RADIUS + 5.0, outline)
            dl.add_circle(center, JOINT_RADIUS + 4.0, imgui.IM_COL32(*SELECTED_COLOR, 255), 0, 2.5)
            dl.add_circle_filled(center, JOINT_RADIUS + 1.0, colors[groups[selected]])
        self.overlay_stats = {"joints": j, "joints_drawn": int(joint_shown.sum()), "bone_pieces_drawn": pieces // 2}
        self._draw_legend(sorted(set(groups), key=list(GROUP_COLORS).index), colors, outline, (ox, oy + h))

    def _draw_legend(self, groups: list[str], colors: dict, outline: int, bottom_left: tuple[float, float]) -> None:
        """Which colour is which group, in the view's bottom-left corner."""
        dl = imgui.get_window_draw_list()
        line = imgui.get_text_line_height()
        x, y = bottom_left[0] + 10.0, bottom_left[1] - 10.0 - line
        for g in groups:
            dl.add_circle_filled((x + 5.0, y + line / 2), JOINT_RADIUS + 1.5, outline)
            dl.add_circle_filled((x + 5.0, y + line / 2), JOINT_RADIUS, colors[g])
            dl.add_text((x + 14.0, y), imgui.IM_COL32(220, 220, 225, 255), g)
            x += 14.0 + imgui.calc_text_size(g).x + 14.0

    def _occluded(self, cam, pix: np.ndarray, depth: np.ndarray, size: tuple[float, float]) -> np.ndarray:
        """(N,) bool: the points (pixels relative to the image, depths) lie behind the splats."""
        if self._occluder_means is None or self._bounds is None:
            return np.zeros(len(depth), dtype=bool)
        gw, gh = int(np.ceil(size[0] / OCCLUSION_CELL)), int(np.ceil(size[1] / OCCLUSION_CELL))
        key = (cam.view.tobytes(), gw, gh, self.pose_key, self._occlusion_serial)
        if self._occlusion is None or self._occlusion[0] != key:
            self._occlusion = (key, self._surface_depth(cam, gw, gh))
        grid = self._occlusion[1]
        cx = np.floor(pix[:, 0] / OCCLUSION_CELL)
        cy = np.floor(pix[:, 1] / OCCLUSION_CELL)
        inside = (cx >= 0) & (cx < gw) & (cy >= 0) & (cy < gh) & np.isfinite(depth)
        surface = np.full(len(depth), np.inf)
        surface[inside] = grid[cy[inside].astype(int), cx[inside].astype(int)]
        tolerance = OCCLUSION_TOLERANCE * float(np.linalg.norm(self._bounds[1] - self._bounds[0]))
        return depth > surface + tolerance

    def _surface_depth(self, cam, gw: int, gh: int) -> np.ndarray:
        """(gh, gw) nearest splat depth per cell (inf where none), posed like the splats."""
        pts = self._occluder_means
        if self.pose_matrices is not None and self._skin is not None:
            index, weight = (a[self._occluder_index] for a in self._skin)
            m = np.asarray(self.pose_matrices, dtype=np.float64)
            if index.max(initial=0) < len(m):
                blend = np.einsum("nk,nkab->nab", weight.astype(np.float64), m[index])
                pts = np.einsum("nab,nb->na", blend[:, :3, :3], pts) + blend[:, :3, 3]
        pix, depth = cam.project(pts)
        cx = np.floor(pix[:, 0] / OCCLUSION_CELL)
        cy = np.floor(pix[:, 1] / OCCLUSION_CELL)
        ok = (depth > cam.near) & (cx >= 0) & (cx < gw) & (cy >= 0) & (cy < gh)
        grid = np.full((gh, gw), np.inf)
        np.minimum.at(grid, (cy[ok].astype(int), cx[ok].astype(int)), depth[ok])
        padded = np.pad(grid, 1, constant_values=np.inf)
        return np.min([padded[dy:dy + gh, dx:dx + gw] for dy in range(3) for dx in range(3)], axis=0)

    def _resize(self, width: int, height: int) -> None:
        if (width, height) == self.size:
            return
        self._release_target()
        self._texture = self.ctx.texture((width, height), 4, dtype="f1")
        self._fbo = self.ctx.framebuffer(color_attachments=[self._texture])
        self.size = (width, height)

    def _render(self, measure: bool, lod: bool = False) -> None:
        """Draw into our framebuffer, then give imgui back the default one and its viewport.
        lod: the view or the pose is moving: draw the steered subset (`lod_budget`)."""
        screen_viewport = self.ctx.viewport
        self._fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        self._fbo.clear(*BACKGROUND)
        if self.has_splats:
            count = self.renderer.count
            if not lod:
                self.lod_budget = None
            elif self.lod_budget is None:
                self.lod_budget = min(count, max(2 * LOD_MIN_SPLATS, count // 4))
            start = time.perf_counter()
            timings = self.renderer.render(self.controller.camera(*self.size), measure=measure,
                                           budget=self.lod_budget if self.lod_budget is not None and
                                           self.lod_budget < count else None)
            if lod:
                self.ctx.finish()
                self._moving_render_ms = 1e3 * (time.perf_counter() - start)
                self.lod_budget = steered_budget(self.lod_budget, self._moving_render_ms, self._rest_ms, count)
            self.frames_rendered += 1
            if measure:
                self.timings.add(timings)
        if self._capture_requested:
            self.captured = self.read_pixels()
            self._capture_requested = False
        self.ctx.screen.use()
        self.ctx.viewport = screen_viewport

    def _detect_click(self, origin: tuple[float, float]) -> None:
        """After the view's button: a left press released within CLICK_SLOP_PX is a click."""
        mouse = imgui.get_mouse_pos()
        if imgui.is_item_activated() and imgui.is_mouse_down(imgui.MouseButton_.left) and not imgui.get_io().key_shift:
            self._press = (mouse.x, mouse.y)
        if imgui.is_item_deactivated() and self._press is not None:
            if np.hypot(mouse.x - self._press[0], mouse.y - self._press[1]) <= CLICK_SLOP_PX:
                self.clicked = (self._press[0] - origin[0], self._press[1] - origin[1])
            self._press = None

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

"""Headless OpenGL 4.3 contexts (EGL, no X server) and offscreen render targets read back to numpy."""

from __future__ import annotations

import threading

import moderngl
import numpy as np

from drive_core.errors import GLUnavailableError
from drive_core.gaussians import Gaussians
from drive_core.render.camera import Camera
from drive_core.render.splat_renderer import SplatRenderer, lod_subset

APT_PACKAGES = "libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri"


def create_headless_context() -> moderngl.Context:
    """A standalone GL 4.3+ context through EGL (works on Mesa llvmpipe without a display)."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=430)
    except Exception as exc:  # moderngl/glcontext raise plain Exceptions for a missing EGL
        raise GLUnavailableError(
            f"no headless OpenGL 4.3 context ({exc}); on Debian/Ubuntu install: apt-get install {APT_PACKAGES}"
        ) from None


_PER_THREAD = threading.local()


def shared_headless_context() -> moderngl.Context:
    """One headless context per thread, created on first use (CLI, rigger views, tests). A GL
    context is current only on the thread that created it, so a worker thread that renders (the
    studio's rigging) gets its own rather than one another thread made."""
    ctx = getattr(_PER_THREAD, "ctx", None)
    if ctx is None:
        ctx = _PER_THREAD.ctx = create_headless_context()
    return ctx


class OffscreenTarget:
    """A colour framebuffer of `width` x `height`; RGBA16F by default so long blending
    chains don't band, or RGBA8."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int, float_color: bool = True):
        self.ctx = ctx
        self.width, self.height = width, height
        dtype = "f2" if float_color else "f1"
        self.texture = ctx.texture((width, height), 4, dtype=dtype)
        self.fbo = ctx.framebuffer(color_attachments=[self.texture])

    def begin(self, background=(0.0, 0.0, 0.0, 1.0)) -> None:
        """Bind, set the viewport and clear to `background` (rgba, premultiplied)."""
        self.fbo.use()
        self.ctx.viewport = (0, 0, self.width, self.height)
        r, g, b, a = (tuple(background) + (1.0,))[:4] if len(background) == 3 else tuple(background)
        self.fbo.clear(r, g, b, a)

    def read(self) -> np.ndarray:
        """(H, W, 4) float32 premultiplied RGBA, row 0 at the top of the image."""
        data = self.fbo.read(components=4, dtype="f4")
        return np.frombuffer(data, dtype=np.float32).reshape(self.height, self.width, 4)[::-1].copy()

    def read_rgb8(self) -> np.ndarray:
        """(H, W, 3) uint8, row 0 at the top: `to_uint8(self.read())` (the colour over an opaque
        background), converted by GL on the way out (clamped and rounded to nearest, as to_uint8
        does), a quarter of the bytes to read and no conversion here (video frames)."""
        data = self.fbo.read(components=3, dtype="f1")
        return np.frombuffer(data, dtype=np.uint8).reshape(self.height, self.width, 3)[::-1].copy()

    def release(self) -> None:
        self.fbo.release()
        self.texture.release()


def to_uint8(rgba: np.ndarray, keep_alpha: bool = False) -> np.ndarray:
    """(H, W, 4) premultiplied float -> (H, W, 3) uint8, or (H, W, 4) straight-alpha uint8."""
    if keep_alpha:
        alpha = rgba[..., 3:4]
        straight = np.where(alpha > 1e-6, rgba[..., :3] / np.maximum(alpha, 1e-6), 0.0)
        out = np.concatenate([straight, alpha], axis=-1)
    else:
        out = rgba[..., :3]
    return (np.clip(out, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def render_images(gaussians: Gaussians, cameras: list[Camera], background=(0.0, 0.0, 0.0, 1.0),
                  ctx: moderngl.Context | None = None, sort: str = "gpu",
                  budget: int | None = None) -> list[np.ndarray]:
    """Render one set from several cameras; returns (H, W, 4) float32 premultiplied images.
    budget: draw at most this many splats, the renderer's level-of-detail subset (lod_subset;
    None: all)."""
    ctx = ctx or shared_headless_context()
    renderer = SplatRenderer(ctx, sort=sort)
    images = []
    try:
        renderer.set_gaussians(gaussians if budget is None else lod_subset(gaussians, budget))
        targets: dict[tuple[int, int], OffscreenTarget] = {}
        for cam in cameras:
            target = targets.get((cam.width, cam.height))
            if target is None:
                target = targets[(cam.width, cam.height)] = OffscreenTarget(ctx, cam.width, cam.height)
            target.begin(background)
            renderer.render(cam)
            images.append(target.read())
        for target in targets.values():
            target.release()
    finally:
        renderer.release()
    return images

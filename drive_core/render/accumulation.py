"""The renderer's own front-to-back accumulation target and the passes that read it: between
draw chunks, marking opaque pixels in its depth buffer (shaders/splat_resolve.glsl) and opaque
tiles in a texture the draw culls splats with (shaders/opaque_tiles.comp); at the end,
compositing the result over the caller's framebuffer."""

from __future__ import annotations

import moderngl

from drive_core.render.shader_loader import compute_shader, program, set_uniforms

#: A pixel whose accumulated alpha reaches this is opaque: what lies behind it would change it by
#: at most (1 - OPAQUE_ALPHA) times its colour, a quarter of a grey level.
OPAQUE_ALPHA = 1.0 - 1.0 / 1024.0
ACCUMULATION_DTYPE = "f4"
OPAQUE_TILE = 8       # pixels on a side of the tiles the draw culls splats on
MAX_CULL_TILES = 16   # splats over more tiles than this are drawn without looking


class AccumulationTarget:
    """An RGBA16F colour texture (premultiplied rgb, alpha) with a depth buffer where the opaque
    pixels are marked (depth 0; cleared to 1), resized to the camera's image on `begin`.

    bounds: the (4,) int32 buffer x0 y0 x1 y1 of the pixels the splats cover (prepare.comp)."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.size = (0, 0)
        self._clear = program(ctx, "splat_resolve.glsl", {"CLEAR": 1})
        self._mark = program(ctx, "splat_resolve.glsl", {"MARK": 1})
        self._composite = program(ctx, "splat_resolve.glsl", {"COMPOSITE": 1})
        self._tiles = compute_shader(ctx, "opaque_tiles.comp", {"TILE": OPAQUE_TILE})
        self._mark["u_opaque"] = OPAQUE_ALPHA
        self._tiles["u_opaque"] = OPAQUE_ALPHA
        self.opaque_tiles: moderngl.Texture | None = None  # R8UI, a texel a tile
        self.tile_grid = (0, 0)  # columns, rows
        self._quads = [ctx.vertex_array(p, []) for p in (self._mark, self._composite, self._clear)]
        self._color: moderngl.Texture | None = None
        self._depth: moderngl.Renderbuffer | None = None
        self._draw_fbo: moderngl.Framebuffer | None = None
        self._mark_fbo: moderngl.Framebuffer | None = None

    def resize(self, width: int, height: int) -> None:
        """Make the target `width` x `height` (kept while the size stays)."""
        if (width, height) != self.size:
            self._release_targets()
            self._color = self.ctx.texture((width, height), 4, dtype=ACCUMULATION_DTYPE)
            self._depth = self.ctx.depth_renderbuffer((width, height))
            self._draw_fbo = self.ctx.framebuffer(color_attachments=[self._color], depth_attachment=self._depth)
            self._draw_fbo.depth_mask = False  # splats test against the marks, never write them
            self._mark_fbo = self.ctx.framebuffer(depth_attachment=self._depth)
            self.size = (width, height)
            self.tile_grid = (-(-width // OPAQUE_TILE), -(-height // OPAQUE_TILE))
            self.opaque_tiles = self.ctx.texture(self.tile_grid, 1, dtype="u1")
            self.opaque_tiles.filter = (moderngl.NEAREST, moderngl.NEAREST)  # an integer texture's must be
            self._tiles["u_tiles"] = self.tile_grid
            for p in (self._clear, self._mark, self._composite):
                set_uniforms(p, u_viewport=(float(width), float(height)))

    def clear(self, bounds: moderngl.Buffer) -> None:
        """Clear the rectangle the splats cover (transparent, nothing opaque)."""
        self._draw_fbo.depth_mask = True
        self._draw_fbo.use()
        self.ctx.enable_only(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "1"
        self._draw_resolve(2, bounds)
        self._draw_fbo.depth_mask = False  # applied when the splats bind it

    def use_for_splats(self) -> None:
        """Bind for a draw chunk: front-to-back blending, fragments behind an opaque mark dropped."""
        self._draw_fbo.use()
        self.ctx.enable_only(moderngl.BLEND | moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<"
        self.ctx.blend_func = moderngl.ONE_MINUS_DST_ALPHA, moderngl.ONE

    def mark_opaque(self, bounds: moderngl.Buffer) -> None:
        """Write depth 0 where the accumulated alpha reached OPAQUE_ALPHA, and `opaque_tiles`
        (a texel a tile, 1 where every pixel of the tile did)."""
        self._mark_fbo.use()
        self.ctx.enable_only(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "1"
        self._draw_resolve(0, bounds)
        self.opaque_tiles.bind_to_image(0, read=False, write=True)
        self._tiles.run(-(-self.tile_grid[0] // 8), -(-self.tile_grid[1] // 8))
        self.ctx.memory_barrier(moderngl.TEXTURE_FETCH_BARRIER_BIT)

    def composite(self, framebuffer: moderngl.Framebuffer, viewport: tuple[int, int, int, int],
                  bounds: moderngl.Buffer) -> None:
        """Blend the accumulation over `framebuffer` (bound again, with `viewport`)."""
        framebuffer.use()
        self.ctx.viewport = viewport
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        self._draw_resolve(1, bounds)

    def _draw_resolve(self, which: int, bounds: moderngl.Buffer) -> None:
        bounds.bind_to_storage_buffer(9)
        if which != 2:  # the clear writes the texture it would read
            self._color.use(location=0)
        self._quads[which].render(mode=moderngl.TRIANGLE_STRIP, vertices=4)

    def _release_targets(self) -> None:
        for obj in (self._draw_fbo, self._mark_fbo, self._color, self._depth, self.opaque_tiles):
            if obj is not None:
                obj.release()

    def release(self) -> None:
        self._release_targets()
        for obj in (*self._quads, self._clear, self._mark, self._composite, self._tiles):
            obj.release()

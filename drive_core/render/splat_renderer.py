"""The one splat renderer: prepare (compute) -> sort (GPU radix or CPU argsort) -> quad corners -> draw.

Where many splats pile up on few pixels the draw goes front to back into the renderer's own
accumulation target in chunks, the following chunks skipping pixels and splats that became
opaque, and the result is composited over the caller's framebuffer; otherwise back to front
straight onto it, in DRAW_PARTS consecutive draws. Both give the image back-to-front blending onto the
framebuffer gives.

Per frame the CPU uploads only uniforms (and bone matrices when a rig is bound); the splats
live on the GPU from `set_gaussians` on. See docs/method.md#renderer and the shaders in shaders/.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import moderngl
import numpy as np

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.render.accumulation import MAX_CULL_TILES, OPAQUE_TILE, AccumulationTarget
from drive_core.render.camera import Camera
from drive_core.render.gl_flush import gl_flush
from drive_core.render.gpu_sort import GpuRadixSort, sort_pairs_on_cpu
from drive_core.render.shader_loader import compute_shader, program, set_uniforms
from drive_core.render.texel_rows import TexelRows

PREPARED_FLOATS = 16  # floats in a PreparedSplat (shaders/splat_layout.glsl)
VERTEX_FLOATS = 8     # floats in a QuadVertex (shaders/splat_layout.glsl), 4 a splat
PREPARE_GROUP = 128   # local_size_x of prepare.comp
SPLATS_PER_CHUNK = 6250  # about this many splats a draw chunk; pixels opaque after one are skipped by the next
MIN_CHUNKS = 4           # fewer would not pay for the accumulation target: one back-to-front draw instead
MAX_CHUNKS = 32          # at most the local size of draw_chunks.comp
CHUNK_PIXELS = 300_000  # pixels the passes between chunks may read a frame (covered rectangle x chunks)
CHUNK_DEPTH = 100        # quad pixels per covered pixel below which skipping does not pay (surfaces)
#: texture units of prepare.comp's texel rows (the accumulation's target is on unit 0)
SPLATS_UNIT, SH_UNIT, SKIN_UNIT, BONES_UNIT = 1, 2, 3, 4
PREPARED_UNIT = 5  # the quad and cull passes' prepared splats (shaders/prepared_rows.glsl)
OPAQUE_TILES_UNIT = 6  # the cull pass's opaque tiles (accumulation.py)
LOD_SEED = 0          # the level-of-detail ranking is a seeded permutation: same set, same subsets
#: The back-to-front draw is issued as this many consecutive draws, each followed by a glFlush:
#: Mesa's llvmpipe bins a draw's triangles on the calling thread and rasterises them on its own
#: threads once the commands are flushed, so the threads rasterise one part while the next is
#: binned instead of waiting for all of it (frames 15-24% shorter at 40k splats, 1280x720, on
#: 2 cores). The image is the same: the parts are drawn in order onto the same target.
DRAW_PARTS = 8


@dataclass(frozen=True)
class FrameTimings:
    """Milliseconds spent in each stage, measured only when `render(..., measure=True)`; the
    visible splats and the draw chunks of the frame always."""

    prepare_ms: float = 0.0
    sort_ms: float = 0.0
    draw_ms: float = 0.0
    visible: int = -1
    chunks: int = 1  # draw chunks: 1 back to front onto the framebuffer, more front to back

    @property
    def total_ms(self) -> float:
        return self.prepare_ms + self.sort_ms + self.draw_ms


def pack_splats(g: Gaussians) -> np.ndarray:
    """(N, 12) float32 rows [mean xyz, opacity, Σ00 Σ01 Σ02 Σ11, Σ12 Σ22 0 0] (prepare.comp's Splat)."""
    cov = g.covariances()
    out = np.zeros((len(g), 12), dtype=np.float32)
    out[:, :3] = g.means
    out[:, 3] = g.opacities
    out[:, 4:8] = cov[:, [0, 0, 0, 1], [0, 1, 2, 1]]
    out[:, 8:10] = cov[:, [1, 2], [2, 2]]
    return out


DRAW_INPUT_BARRIER = (moderngl.SHADER_STORAGE_BARRIER_BIT | moderngl.COMMAND_BARRIER_BIT
                      | moderngl.ELEMENT_ARRAY_BARRIER_BIT | moderngl.VERTEX_ATTRIB_ARRAY_BARRIER_BIT)
EMPTY_BOUNDS = np.array([2**31 - 1, 2**31 - 1, -(2**31), -(2**31), 0], dtype=np.int32).tobytes()


def draw_chunks(visible: int, covered_pixels: int, quad_pixels: int) -> int:
    """How many chunks to draw `visible` splats whose quads cover `quad_pixels` pixels over a
    `covered_pixels` rectangle in: one where they lie fewer than CHUNK_DEPTH deep (a surface's
    few layers: what opaque pixels hide is not worth the passes), else more for more splats
    (finer culling), fewer for a larger rectangle (each chunk after the first costs passes over it)."""
    if quad_pixels < CHUNK_DEPTH * covered_pixels:
        return 1
    chunks = min(MAX_CHUNKS, visible // SPLATS_PER_CHUNK, CHUNK_PIXELS // max(covered_pixels, 1))
    return int(chunks) if chunks >= MIN_CHUNKS else 1


def chunk_growth(chunks: int) -> float:
    """Ratio of consecutive chunk lengths: the front chunk is about 3% of the splats for 8 chunks,
    0.5% for 32 (most pixels become opaque in the first few percent)."""
    return 1.0 + 3.2 / max(chunks, 2)


def lod_ranks(n: int) -> np.ndarray:
    """(n,) uint32: each splat's place in the level-of-detail order, a seeded permutation, so any
    budget draws a uniform random subset and a larger budget a superset of a smaller one's."""
    ranks = np.empty(n, dtype=np.uint32)
    ranks[np.random.default_rng(LOD_SEED).permutation(n)] = np.arange(n, dtype=np.uint32)
    return ranks


def lod_scale(count: int, drawn: int) -> float:
    """Factor on the standard deviations of `drawn` of `count` splats: the cube root of
    count / drawn keeps the volume they fill (1 when every splat is drawn)."""
    return (count / drawn) ** (1.0 / 3.0)


def lod_subset(g: Gaussians, budget: int) -> Gaussians:
    """The splats `render(budget=budget)` draws, scaled as it scales them, as a set of their own
    (at most `budget` splats; g itself when it has no more): for one-off renders, which then
    upload and prepare only these."""
    if budget >= len(g):
        return g
    kept = g.subset(np.flatnonzero(lod_ranks(len(g)) < budget))
    return kept.replace(log_scales=kept.log_scales + np.float32(np.log(lod_scale(len(g), budget))))


class SplatRenderer:
    """Renders one `Gaussians` set into the currently bound framebuffer of `ctx`.

    sort: "gpu" (compute radix sort) or "cpu" (read keys back, numpy argsort, upload order).
    key_bits: depth key precision, 16 (2 radix passes; depth quantised over the set's depth
        span in this view) or 32 (4 passes; exact float order).
    skip_opaque: where many splats pile up on few pixels (draw_chunks), draw front to back in
        chunks, skipping pixels whose accumulated alpha reached accumulation.OPAQUE_ALPHA and
        splats over opaque tiles only; False: always one back-to-front draw, every fragment
        blended (the reference image).
    """

    def __init__(self, ctx: moderngl.Context, sort: str = "gpu", key_bits: int = 16, skip_opaque: bool = True):
        if sort not in ("gpu", "cpu"):
            raise DriveValueError(f"sort must be 'gpu' or 'cpu', got {sort!r}")
        self.ctx = ctx
        self.sort_mode = sort
        self.key_bits = key_bits
        self.skip_opaque = skip_opaque
        self.count = 0
        self.sh_coeffs = 0
        self._prepare: moderngl.ComputeShader | None = None
        self._draw = program(ctx, "splat_draw.glsl")
        self._cull = compute_shader(ctx, "cull_chunk.comp", {"TILE": OPAQUE_TILE, "MAX_CULL_TILES": MAX_CULL_TILES})
        self._chunker = compute_shader(ctx, "draw_chunks.comp")
        self._quad_vertices = compute_shader(ctx, "quad_vertices.comp")
        for shader in (self._cull, self._quad_vertices):
            shader["u_prepared"] = PREPARED_UNIT
        self._cull["u_opaque_tiles"] = OPAQUE_TILES_UNIT
        self._quads: moderngl.VertexArray | None = None         # fixed indices: every sorted splat
        self._culled_quads: moderngl.VertexArray | None = None  # cull_chunk.comp's indices
        self._chunk_commands = ctx.buffer(reserve=20 * MAX_CHUNKS)
        self._part_commands = ctx.buffer(reserve=20 * MAX_CHUNKS * DRAW_PARTS)
        self._chunk_groups = ctx.buffer(reserve=16 * MAX_CHUNKS)
        self._bounds = ctx.buffer(reserve=20)
        self._accumulation = AccumulationTarget(ctx)
        self._sorter = GpuRadixSort(ctx, 1, key_bits)
        self._command = ctx.buffer(reserve=16)
        self._buffers: dict[str, moderngl.Buffer] = {}
        self._tables: dict[str, TexelRows] = {}  # "splats" (pack_splats rows), "sh", "prepared", "skin"
        self._bones = TexelRows.of(ctx, np.eye(4, dtype=np.float32).reshape(1, 16))
        self._bone_count = 1
        self._skinned = False
        self._center = np.zeros(3)
        self._radius = 0.0
        self._pose_reach = 0.0  # how far bone matrices can move a splat beyond the rest bounds

    # ------------------------------------------------------------------ data
    def set_gaussians(self, g: Gaussians) -> None:
        """Upload a set (done once; per-frame work reads it on the GPU). Drops any skin binding."""
        if len(g) == 0:
            raise DriveValueError("cannot render an empty Gaussian set")
        n = len(g)
        self._release_buffers()
        if self._prepare is None or g.sh.shape[1] != self.sh_coeffs:
            if self._prepare is not None:
                self._prepare.release()
            self.sh_coeffs = g.sh.shape[1]
            self._prepare = compute_shader(self.ctx, "prepare.comp", {"SH_COEFFS": self.sh_coeffs, "KEY_BITS": self.key_bits})
            set_uniforms(self._prepare, u_splats=SPLATS_UNIT, u_sh=SH_UNIT, u_skin=SKIN_UNIT, u_bones=BONES_UNIT)
        self.count = n
        self._tables = {"splats": TexelRows.of(self.ctx, pack_splats(g)),
                        "sh": TexelRows.of(self.ctx, g.sh.reshape(n, -1)),
                        "prepared": TexelRows(self.ctx, n, PREPARED_FLOATS)}
        self._buffers = {
            "prepared": self.ctx.buffer(reserve=self._tables["prepared"].nbytes),  # prepare.comp writes, copied to the table
            "vertices": self.ctx.buffer(reserve=4 * 4 * VERTEX_FLOATS * n),  # quad_vertices.comp writes them
            "keys": self.ctx.buffer(reserve=4 * n),
            "values": self.ctx.buffer(reserve=4 * n),
            "lod_rank": self.ctx.buffer(lod_ranks(n).tobytes()),
        }
        self._sorter.reserve(n)
        quad = np.array([0, 1, 2, 2, 1, 3], dtype=np.uint32)
        indices = quad[None, :] + 4 * np.arange(n, dtype=np.uint32)[:, None]  # (N, 6): two triangles a splat
        self._buffers["quad_indices"] = self.ctx.buffer(indices.tobytes())
        self._buffers["culled_indices"] = self.ctx.buffer(reserve=4 * 6 * n)  # cull_chunk.comp writes them
        for vao in (self._quads, self._culled_quads):
            if vao is not None:
                vao.release()
        self._quads, self._culled_quads = (
            self.ctx.vertex_array(self._draw, [(self._buffers["vertices"], "4f 4f", "in_position_axes", "in_color")],
                                  index_buffer=self._buffers[name], index_element_size=4)
            for name in ("quad_indices", "culled_indices"))
        self._skinned = False
        lo, hi = g.means.min(axis=0).astype(np.float64), g.means.max(axis=0).astype(np.float64)
        self._center = 0.5 * (lo + hi)
        self._radius = 0.5 * float(np.linalg.norm(hi - lo)) + 3.0 * float(g.scales.max())

    def set_colors(self, sh: np.ndarray) -> None:
        """Replace the uploaded set's colours: sh (N, K, 3) SH coefficients of the same count and
        degree as `set_gaussians` uploaded. Only the colour buffer is written; the geometry, the
        skin binding and the bone matrices stay."""
        sh = np.ascontiguousarray(sh, dtype=np.float32)
        if self.count == 0 or sh.shape != (self.count, self.sh_coeffs, 3):
            raise DriveValueError(f"colours must be ({self.count}, {self.sh_coeffs}, 3), got {sh.shape}")
        self._tables["sh"].write(sh.reshape(self.count, -1))

    def set_skin(self, joint_index: np.ndarray, joint_weight: np.ndarray) -> None:
        """Bind top-4 skinning: joint_index (N, 4) int, joint_weight (N, 4) float (rows sum to 1)."""
        joint_index = np.ascontiguousarray(joint_index, dtype=np.int32)
        joint_weight = np.ascontiguousarray(joint_weight, dtype=np.float32)
        if joint_index.shape != (self.count, 4) or joint_weight.shape != (self.count, 4):
            raise DriveValueError(f"skin arrays must be ({self.count}, 4), got {joint_index.shape} and {joint_weight.shape}")
        if joint_index.min() < 0:
            raise DriveValueError("skin joint indices must be >= 0")
        if "skin" in self._tables:
            self._tables.pop("skin").release()
        self._tables["skin"] = TexelRows.of(self.ctx, np.concatenate([joint_index.astype(np.float32), joint_weight], axis=1))
        self._skinned = True
        self._max_joint = int(joint_index.max())

    def clear_skin(self) -> None:
        self._skinned = False

    def set_bone_matrices(self, matrices: np.ndarray) -> None:
        """matrices: (B, 4, 4) skinning matrices (world_pose @ inverse_bind), column vectors."""
        m = np.asarray(matrices, dtype=np.float32)
        if m.ndim != 3 or m.shape[1:] != (4, 4):
            raise DriveValueError(f"bone matrices must be (B, 4, 4), got {m.shape}")
        rows = m.transpose(0, 2, 1).reshape(len(m), 16)  # GLSL mat4 is column-major
        moved = m[:, :3, :3].astype(np.float64) @ self._center + m[:, :3, 3] - self._center
        self._pose_reach = float(np.linalg.norm(moved, axis=1).max()) + self._radius * (
            float(np.linalg.norm(m[:, :3, :3], ord=2, axis=(1, 2)).max()) - 1.0)
        if len(m) != self._bone_count:
            self._bones.release()
            self._bones = TexelRows.of(self.ctx, rows)
            self._bone_count = len(m)
        else:
            self._bones.write(rows)

    # ------------------------------------------------------------------ frame
    def render(self, camera: Camera, measure: bool = False, budget: int | None = None) -> FrameTimings:
        """Draw the splats over the bound framebuffer (viewport = camera size), as back-to-front
        blending onto it would. The caller clears it.

        budget: level of detail while the camera or the pose moves: at most this many splats, a
            fixed, spatially uniform subset (the same one every frame), each standard deviation
            scaled by lod_scale(count, budget) so the subset covers what the whole set does.
            None (or >= count): every splat, the full-quality image.
        With `measure`, the GPU is synchronised after each stage to time it (slower)."""
        if self.count == 0:
            raise DriveValueError("no Gaussians set")
        if budget is not None and budget < 1:
            raise DriveValueError(f"budget must be at least 1 splat, got {budget}")
        if self._skinned and self._max_joint >= self._bone_count:
            raise DriveValueError(f"skin uses joint {self._max_joint} but only {self._bone_count} bone matrices are set")
        drawn = self.count if budget is None else min(budget, self.count)
        framebuffer, viewport = self.ctx.fbo, self.ctx.viewport
        t0 = self._clock(measure)
        self._run_prepare(camera, drawn)
        t1 = self._clock(measure)
        visible = self.visible_count()  # the CPU sort, the chunks and the draw parts need it
        if self.sort_mode == "gpu":
            self._sorter.sort(self._buffers["keys"], self._buffers["values"], self._command)
        else:
            sort_pairs_on_cpu(self._buffers["keys"], self._buffers["values"], visible)
        chunks = self._chunk_count(visible)
        if chunks > 1:
            self._split_chunks(chunks)
        t2 = self._clock(measure)
        if chunks > 1:
            self._accumulation.resize(camera.width, camera.height)
            self._accumulation.clear(self._bounds)
            self._draw_front_to_back(camera, chunks)
            self._accumulation.composite(framebuffer, viewport, self._bounds)
        else:
            self._draw_back_to_front(camera, visible)
        t3 = self._clock(measure)
        return FrameTimings(1e3 * (t1 - t0), 1e3 * (t2 - t1), 1e3 * (t3 - t2), visible, chunks)

    def visible_count(self) -> int:
        """Splats that passed culling in the last frame (reads 4 bytes back)."""
        return int(np.frombuffer(self._command.read(size=8), dtype=np.uint32)[1])

    def prepared_arrays(self) -> dict[str, np.ndarray]:
        """Read the last frame's prepare output back (tests and debugging).

        Returns center (N, 2) px, depth (N,), radius (N,), conic (N, 3), opacity (N,),
        color (N, 3), visible (N,) bool (drawn), and the sorted draw order (visible,) of splat
        indices, near to far."""
        raw = np.frombuffer(self._buffers["prepared"].read(size=4 * PREPARED_FLOATS * self.count),
                            dtype=np.float32).reshape(self.count, PREPARED_FLOATS)
        visible = self.visible_count()
        order = np.frombuffer(self._buffers["values"].read(size=4 * visible), dtype=np.uint32).copy()
        mask = np.zeros(self.count, dtype=bool)
        mask[order] = True
        return {
            "center": raw[:, 0:2].copy(), "depth": raw[:, 2].copy(), "radius": raw[:, 3].copy(),
            "conic": raw[:, 4:7].copy(), "opacity": raw[:, 7].copy(), "color": raw[:, 8:11].copy(),
            "visible": mask, "order": order,
        }

    def _clock(self, measure: bool) -> float:
        if measure:
            self.ctx.finish()
        return time.perf_counter()

    def _run_prepare(self, camera: Camera, drawn: int) -> None:
        b = self._buffers
        self._command.write(np.array([4, 0, 0, 0], dtype=np.uint32).tobytes())
        self._bounds.write(EMPTY_BOUNDS)
        self._tables["splats"].use(SPLATS_UNIT)
        self._tables["sh"].use(SH_UNIT)
        for slot, name in ((2, "prepared"), (3, "keys"), (4, "values")):
            b[name].bind_to_storage_buffer(slot)
        self._command.bind_to_storage_buffer(5)
        if self._skinned:
            self._tables["skin"].use(SKIN_UNIT)
            self._bones.use(BONES_UNIT)
        self._bounds.bind_to_storage_buffer(9)
        b["lod_rank"].bind_to_storage_buffer(10)
        p = self._prepare
        view = camera.view
        # depth span of the (posed) set's bounding sphere in this view, for quantised keys
        center_depth = -(view[2, :3] @ self._center + view[2, 3])
        reach = self._radius + (max(self._pose_reach, 0.0) if self._skinned else 0.0)
        uniforms = {
            "u_count": self.count,
            "u_view": tuple(view.T.astype(np.float32).ravel()),
            "u_camera_pos": tuple(camera.position),
            "u_focal": camera.focal,
            "u_principal": camera.principal,
            "u_viewport": (float(camera.width), float(camera.height)),
            "u_tan_half_fov": camera.tan_half_fov,
            "u_near": camera.near,
            "u_key_depth_range": (center_depth - reach, center_depth + reach),
            "u_use_lbs": self._skinned,
            "u_budget": drawn,
            "u_lod_scale": lod_scale(self.count, drawn),
        }
        set_uniforms(p, **uniforms)
        p.run(-(-self.count // PREPARE_GROUP))
        self.ctx.memory_barrier(moderngl.SHADER_STORAGE_BARRIER_BIT | moderngl.PIXEL_BUFFER_BARRIER_BIT)
        self._tables["prepared"].copy_from(b["prepared"])

    def _chunk_count(self, visible: int) -> int:
        """Chunks for this frame, from the `visible` count and the covered pixels (20 bytes read back)."""
        if not self.skip_opaque:
            return 1
        bounds = self._bounds.read()
        x0, y0, x1, y1 = np.frombuffer(bounds[:16], dtype=np.int32).astype(np.int64)
        quad_pixels = int(np.frombuffer(bounds[16:], dtype=np.uint32)[0])
        return draw_chunks(visible, max(0, x1 - x0) * max(0, y1 - y0), quad_pixels)

    def _split_chunks(self, chunks: int) -> None:
        """Write the draw chunks' commands and their cull passes' group counts."""
        self._command.bind_to_storage_buffer(5)
        self._chunk_commands.bind_to_storage_buffer(7)
        self._chunk_groups.bind_to_storage_buffer(8)
        if self._part_commands.size < 20 * chunks * DRAW_PARTS:
            self._part_commands.orphan(20 * chunks * DRAW_PARTS)
        self._part_commands.bind_to_storage_buffer(10)
        set_uniforms(self._chunker, u_chunks=chunks, u_chunk_growth=chunk_growth(chunks), u_parts=DRAW_PARTS)
        self._chunker.run(1)

    def _write_quads(self, camera: Camera, reverse: bool) -> None:
        """Write the visible splats' quad vertices in draw order: all of them far to near with
        `reverse` (one back-to-front draw), else near to far those of the first draw chunk (the
        culling writes the others')."""
        self._bind_quad_inputs()
        self._command.bind_to_storage_buffer(5)
        self._chunk_commands.bind_to_storage_buffer(7)
        set_uniforms(self._quad_vertices, u_reverse=reverse, u_first_chunk=not reverse,
                     u_viewport=(float(camera.width), float(camera.height)))
        self._quad_vertices.run(max(1, -(-self.count // PREPARE_GROUP)))
        self.ctx.memory_barrier(DRAW_INPUT_BARRIER)

    def _bind_quad_inputs(self) -> None:
        """Bind the prepared splats (texture unit PREPARED_UNIT), their sorted order (4) and the
        quad vertices (6)."""
        self._tables["prepared"].use(PREPARED_UNIT)
        self._buffers["values"].bind_to_storage_buffer(4)
        self._buffers["vertices"].bind_to_storage_buffer(6)

    def _cull_chunk(self, chunk: int) -> None:
        """Write the indices of a chunk after the first, culled against the opaque tiles, and
        the vertices of the quads it keeps (clipped to the tiles that are not opaque)."""
        self._bind_quad_inputs()
        self._chunk_commands.bind_to_storage_buffer(7)
        self._accumulation.opaque_tiles.use(location=OPAQUE_TILES_UNIT)
        self._buffers["culled_indices"].bind_to_storage_buffer(12)
        self._cull["u_chunk"] = chunk
        self._cull.run_indirect(self._chunk_groups, offset=16 * chunk)
        self.ctx.memory_barrier(DRAW_INPUT_BARRIER)

    def _draw_back_to_front(self, camera: Camera, visible: int) -> None:
        """The `visible` sorted splats far to near, blended onto the bound framebuffer, in
        DRAW_PARTS consecutive draws."""
        self._write_quads(camera, reverse=True)
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        edges = np.linspace(0, visible, DRAW_PARTS + 1).astype(np.int64)
        for start, stop in zip(edges[:-1], edges[1:]):
            if stop > start:
                self._quads.render(mode=moderngl.TRIANGLES, vertices=int(6 * (stop - start)), first=int(6 * start))
                gl_flush()

    def _draw_front_to_back(self, camera: Camera, chunks: int) -> None:
        """The sorted list in `chunks` chunks into the accumulation target, marking opaque pixels
        and tiles between them."""
        self._write_quads(camera, reverse=False)
        viewport = (float(camera.width), float(camera.height))
        set_uniforms(self._cull, u_viewport=viewport, u_tiles=self._accumulation.tile_grid)
        for chunk in range(chunks):
            if chunk:
                self._accumulation.mark_opaque(self._bounds)
                self._cull_chunk(chunk)
            self._accumulation.use_for_splats()
            quads = self._culled_quads if chunk else self._quads
            for part in range(chunk * DRAW_PARTS, (chunk + 1) * DRAW_PARTS):
                quads.render_indirect(self._part_commands, mode=moderngl.TRIANGLES, count=1, first=part)
                gl_flush()

    # ------------------------------------------------------------------ cleanup
    def _release_buffers(self) -> None:
        for buf in (*self._buffers.values(), *self._tables.values()):
            buf.release()
        self._buffers, self._tables = {}, {}

    def release(self) -> None:
        self._release_buffers()
        for obj in (self._prepare, self._draw, self._cull, self._chunker, self._quad_vertices, self._quads,
                    self._culled_quads, self._command,
                    self._chunk_commands, self._part_commands, self._chunk_groups, self._bounds, self._bones):
            if obj is not None:
                obj.release()
        self._accumulation.release()
        self._sorter.release()

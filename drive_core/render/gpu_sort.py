"""GPU radix sort of (key, value) uint32 pairs in compute shaders (shaders/radix_sort.comp).

The element count is read on the GPU from a draw-command buffer (its second uint), so sorting
the splats that the prepare pass found visible needs no read-back.
"""

from __future__ import annotations

import moderngl
import numpy as np

from drive_core.errors import DriveValueError
from drive_core.render.shader_loader import compute_shader

GROUP = 64          # local_size_x of every stage
STAGES = ("HISTOGRAM", "SCAN_BLOCKS", "SCAN_TOP", "SCAN_APPLY", "SCATTER")


class GpuRadixSort:
    """Sorts `keys`/`values` buffers of up to `capacity` uint32s, ascending and stable.

    After `sort()`, the sorted pairs are back in the buffers passed in (the pass count is even).
    """

    def __init__(self, ctx: moderngl.Context, capacity: int, key_bits: int = 32,
                 radix_bits: int = 8, tile: int = 1024, scan_block: int = 256):
        if key_bits % (2 * radix_bits) or not 0 < key_bits <= 32:
            raise DriveValueError(f"key_bits must be an even multiple of {radix_bits} up to 32, got {key_bits}")
        self.ctx = ctx
        self.key_bits = key_bits
        self.radix_bits, self.tile, self.scan_block = radix_bits, tile, scan_block
        defines = {"RADIX_BITS": radix_bits, "TILE": tile, "SCAN_BLOCK": scan_block}
        self.programs = {stage: compute_shader(ctx, "radix_sort.comp", {stage: 1, **defines}) for stage in STAGES}
        self.capacity = 0
        self._buffers: list[moderngl.Buffer] = []
        self.reserve(capacity)

    def reserve(self, capacity: int) -> None:
        """Make room for `capacity` elements (buffers only grow)."""
        if capacity <= self.capacity:
            return
        for buf in self._buffers:
            buf.release()
        self.capacity = capacity
        self.tiles = max(1, -(-capacity // self.tile))
        self.blocks = max(1, -(-((1 << self.radix_bits) * self.tiles) // self.scan_block))
        self.hist = self.ctx.buffer(reserve=4 * (1 << self.radix_bits) * self.tiles)
        self.block_sums = self.ctx.buffer(reserve=4 * self.blocks)
        self.keys_tmp = self.ctx.buffer(reserve=4 * capacity)
        self.values_tmp = self.ctx.buffer(reserve=4 * capacity)
        self._buffers = [self.hist, self.block_sums, self.keys_tmp, self.values_tmp]

    def sort(self, keys: moderngl.Buffer, values: moderngl.Buffer, count_buffer: moderngl.Buffer) -> None:
        """Sort the first `count` pairs, count being uint #1 of `count_buffer` (a draw command)."""
        count_buffer.bind_to_storage_buffer(5)
        self.hist.bind_to_storage_buffer(9)
        self.block_sums.bind_to_storage_buffer(10)
        tile_groups = -(-self.tiles // GROUP)
        block_groups = -(-self.blocks // GROUP)
        src, dst = (keys, values), (self.keys_tmp, self.values_tmp)
        barrier = moderngl.SHADER_STORAGE_BARRIER_BIT
        for p in self.programs.values():
            _set_uniforms(p, u_tiles=self.tiles, u_blocks=self.blocks)
        for shift in range(0, self.key_bits, self.radix_bits):
            src[0].bind_to_storage_buffer(11)
            src[1].bind_to_storage_buffer(12)
            dst[0].bind_to_storage_buffer(13)
            dst[1].bind_to_storage_buffer(14)
            hist, scatter = self.programs["HISTOGRAM"], self.programs["SCATTER"]
            _set_uniforms(hist, u_shift=shift)
            _set_uniforms(scatter, u_shift=shift)
            hist.run(tile_groups)
            self.ctx.memory_barrier(barrier)
            self.programs["SCAN_BLOCKS"].run(block_groups)
            self.ctx.memory_barrier(barrier)
            self.programs["SCAN_TOP"].run(1)
            self.ctx.memory_barrier(barrier)
            self.programs["SCAN_APPLY"].run(block_groups)
            self.ctx.memory_barrier(barrier)
            scatter.run(tile_groups)
            self.ctx.memory_barrier(barrier)
            src, dst = dst, src

    def release(self) -> None:
        for buf in self._buffers:
            buf.release()
        for p in self.programs.values():
            p.release()


def _set_uniforms(program: moderngl.ComputeShader | moderngl.Program, **values) -> None:
    """Set the uniforms a stage actually uses (the compiler drops unused ones)."""
    for name, value in values.items():
        if name in program:
            program[name] = value


def sort_on_gpu(ctx: moderngl.Context, keys: np.ndarray, values: np.ndarray | None = None,
                key_bits: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """Convenience for tests and benches: sort uint32 `keys` (N,) with `values` (N,) (default
    arange) on the GPU and read both back."""
    keys = np.ascontiguousarray(keys, dtype=np.uint32)
    n = len(keys)
    values = np.arange(n, dtype=np.uint32) if values is None else np.ascontiguousarray(values, dtype=np.uint32)
    sorter = GpuRadixSort(ctx, max(n, 1), key_bits)
    kbuf, vbuf = ctx.buffer(keys.tobytes() or b"\0" * 4), ctx.buffer(values.tobytes() or b"\0" * 4)
    count = ctx.buffer(np.array([4, n, 0, 0], dtype=np.uint32).tobytes())
    try:
        sorter.sort(kbuf, vbuf, count)
        out_k = np.frombuffer(kbuf.read(size=4 * n), dtype=np.uint32).copy()
        out_v = np.frombuffer(vbuf.read(size=4 * n), dtype=np.uint32).copy()
    finally:
        for b in (kbuf, vbuf, count):
            b.release()
        sorter.release()
    return out_k, out_v

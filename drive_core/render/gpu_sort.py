"""GPU radix sort of (key, value) uint32 pairs in compute shaders (shaders/radix_sort.comp).

The element count is read on the GPU from a draw-command-shaped buffer (its second uint), so
sorting the splats that the prepare pass found visible needs no read-back.
"""

from __future__ import annotations

import moderngl
import numpy as np

from drive_core.errors import DriveValueError
from drive_core.render.gpu_scan import GpuPrefixScan
from drive_core.render.shader_loader import compute_shader, set_uniforms

GROUP = 64  # local_size_x of radix_sort.comp


class GpuRadixSort:
    """Sorts `keys`/`values` buffers of up to `capacity` uint32s, ascending and stable, on the
    low `key_bits` bits. After `sort()`, the sorted pairs are back in the buffers passed in."""

    def __init__(self, ctx: moderngl.Context, capacity: int, key_bits: int = 32,
                 radix_bits: int = 8, tile: int = 1024):
        if key_bits % radix_bits or not 0 < key_bits <= 32:
            raise DriveValueError(f"key_bits must be a multiple of {radix_bits} up to 32, got {key_bits}")
        self.ctx = ctx
        self.key_bits = key_bits
        self.radix_bits, self.tile = radix_bits, tile
        defines = {"RADIX_BITS": radix_bits, "TILE": tile}
        self.histogram = compute_shader(ctx, "radix_sort.comp", {"HISTOGRAM": 1, **defines})
        self.scatter = compute_shader(ctx, "radix_sort.comp", {"SCATTER": 1, **defines})
        self.scan = GpuPrefixScan(ctx)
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
        self.hist = self.ctx.buffer(reserve=4 * (1 << self.radix_bits) * self.tiles)
        self.keys_tmp = self.ctx.buffer(reserve=4 * capacity)
        self.values_tmp = self.ctx.buffer(reserve=4 * capacity)
        self._buffers = [self.hist, self.keys_tmp, self.values_tmp]

    def sort(self, keys: moderngl.Buffer, values: moderngl.Buffer, count_buffer: moderngl.Buffer) -> None:
        """Sort the first `count` pairs, count being uint #1 of `count_buffer`."""
        groups = -(-self.tiles // GROUP)
        src, dst = (keys, values), (self.keys_tmp, self.values_tmp)
        barrier = moderngl.SHADER_STORAGE_BARRIER_BIT
        hist_length = (1 << self.radix_bits) * self.tiles
        for shift in range(0, self.key_bits, self.radix_bits):
            for program in (self.histogram, self.scatter):
                set_uniforms(program, u_tiles=self.tiles, u_shift=shift)
            count_buffer.bind_to_storage_buffer(5)
            self.hist.bind_to_storage_buffer(9)
            src[0].bind_to_storage_buffer(11)
            src[1].bind_to_storage_buffer(12)
            dst[0].bind_to_storage_buffer(13)
            dst[1].bind_to_storage_buffer(14)
            self.histogram.run(groups)
            self.ctx.memory_barrier(barrier)
            self.scan.scan(self.hist, hist_length)
            count_buffer.bind_to_storage_buffer(5)
            self.hist.bind_to_storage_buffer(9)
            self.scatter.run(groups)
            self.ctx.memory_barrier(barrier)
            src, dst = dst, src
        if src[0] is not keys:  # an odd number of passes left the result in the scratch buffers
            self.ctx.copy_buffer(keys, src[0], size=min(keys.size, src[0].size))
            self.ctx.copy_buffer(values, src[1], size=min(values.size, src[1].size))
            self.ctx.memory_barrier(barrier)

    def release(self) -> None:
        for buf in self._buffers:
            buf.release()
        self.histogram.release()
        self.scatter.release()
        self.scan.release()


def sort_pairs_on_cpu(keys: moderngl.Buffer, values: moderngl.Buffer, count: int) -> None:
    """The CPU fallback: read `count` pairs back, sort by key and then by value (splat index), so
    equal keys draw in the same order whatever order the prepare stage's atomics wrote them in;
    upload the sorted values (the draw reads only the order; keys stay as they were)."""
    k = np.frombuffer(keys.read(size=4 * count), dtype=np.uint32)
    v = np.frombuffer(values.read(size=4 * count), dtype=np.uint32)
    values.write(v[np.lexsort((v, k))].tobytes())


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

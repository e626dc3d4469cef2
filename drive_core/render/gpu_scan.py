"""GPU exclusive prefix sum of a uint32 buffer in place (shaders/prefix_scan.comp)."""

from __future__ import annotations

import moderngl

from drive_core.render.shader_loader import compute_shader, set_uniforms

GROUP = 64  # local_size_x of prefix_scan.comp
STAGES = ("SCAN_BLOCKS", "SCAN_TOP", "SCAN_APPLY")


class GpuPrefixScan:
    """Exclusive scan of the first `length` uints of a buffer, any length up to `capacity`."""

    def __init__(self, ctx: moderngl.Context, scan_block: int = 256):
        self.ctx = ctx
        self.scan_block = scan_block
        self.programs = [compute_shader(ctx, "prefix_scan.comp", {stage: 1, "SCAN_BLOCK": scan_block}) for stage in STAGES]
        self._block_sums: moderngl.Buffer | None = None
        self._blocks_capacity = 0

    def scan(self, data: moderngl.Buffer, length: int) -> None:
        """data[i] <- sum(data[:i]) for i < length."""
        blocks = max(1, -(-length // self.scan_block))
        if blocks > self._blocks_capacity:
            if self._block_sums is not None:
                self._block_sums.release()
            self._block_sums = self.ctx.buffer(reserve=4 * blocks)
            self._blocks_capacity = blocks
        data.bind_to_storage_buffer(9)
        self._block_sums.bind_to_storage_buffer(10)
        groups = -(-blocks // GROUP)
        barrier = moderngl.SHADER_STORAGE_BARRIER_BIT
        for program, n_groups in zip(self.programs, (groups, 1, groups)):
            set_uniforms(program, u_length=length, u_blocks=blocks)
            program.run(n_groups)
            self.ctx.memory_barrier(barrier)

    def release(self) -> None:
        for p in self.programs:
            p.release()
        if self._block_sums is not None:
            self._block_sums.release()

"""Texel rows: per-splat floats in an RGBA32F texture, read back through the same GLSL helper
the render passes use (shaders/texel_rows.glsl)."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.errors import DriveValueError
from drive_core.render.shader_loader import compute_shader
from drive_core.render.texel_rows import ROWS_PER_LINE, TexelRows
from drive_core.resources import shader_dir

pytestmark = pytest.mark.gl

GATHER = """#version 430
layout(local_size_x = 64) in;
#include "texel_rows.glsl"
uniform sampler2D u_table;
uniform uint u_count;
uniform uint u_texels;
layout(std430, binding = 0) writeonly buffer Out { vec4 out_texels[]; };
void main() {
    uint row = gl_GlobalInvocationID.x;
    if (row >= u_count) return;
    for (uint k = 0u; k < u_texels; ++k) out_texels[row * u_texels + k] = row_texel(u_table, row, u_texels, k);
}
"""


def gathered(ctx, table: TexelRows, folder) -> np.ndarray:
    """(count, 4 * texels) what row_texel reads for every row (the shader compiled from `folder`,
    next to a copy of the shipped texel_rows.glsl)."""
    (folder / "texel_rows.glsl").write_text((shader_dir() / "texel_rows.glsl").read_text())
    (folder / "gather.comp").write_text(GATHER)
    shader = compute_shader(ctx, "gather.comp", root=folder)
    out = ctx.buffer(reserve=16 * table.texels * table.count)
    try:
        table.use(0)
        shader["u_table"], shader["u_count"], shader["u_texels"] = 0, table.count, table.texels
        out.bind_to_storage_buffer(0)
        shader.run(-(-table.count // 64))
        return np.frombuffer(out.read(), dtype=np.float32).reshape(table.count, 4 * table.texels)
    finally:
        out.release()
        shader.release()


def test_rows_across_texture_lines_read_back_exactly_with_zero_padding(gl_ctx, tmp_path):
    rows = np.random.default_rng(0).normal(size=(2 * ROWS_PER_LINE + 37, 27)).astype(np.float32)  # 3 lines, 7 texels
    table = TexelRows.of(gl_ctx, rows)
    try:
        got = gathered(gl_ctx, table, tmp_path)
    finally:
        table.release()
    np.testing.assert_array_equal(got[:, :27], rows)
    assert not got[:, 27:].any()


def test_copy_from_a_buffer_fills_the_rows_in_order(gl_ctx, tmp_path):
    table = TexelRows(gl_ctx, ROWS_PER_LINE + 5, 16)
    rows = np.arange(table.nbytes // 4, dtype=np.float32).reshape(-1, 16)
    buffer = gl_ctx.buffer(rows.tobytes())
    try:
        table.copy_from(buffer)
        got = gathered(gl_ctx, table, tmp_path)
    finally:
        buffer.release()
        table.release()
    np.testing.assert_array_equal(got, rows[:ROWS_PER_LINE + 5])


def test_shape_errors_name_the_problem(gl_ctx):
    limit = int(gl_ctx.info["GL_MAX_TEXTURE_SIZE"])
    with pytest.raises(DriveValueError, match="do not fit"):
        TexelRows(gl_ctx, limit * ROWS_PER_LINE + 1, 4)
    with pytest.raises(DriveValueError, match="needs rows"):
        TexelRows(gl_ctx, 0, 4)
    table = TexelRows(gl_ctx, 3, 5)
    try:
        with pytest.raises(DriveValueError, match=r"must be \(3, 5\)"):
            table.write(np.zeros((3, 4), np.float32))
    finally:
        table.release()

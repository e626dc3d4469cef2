"""Rows of floats (one per splat, or per bone) kept in an RGBA32F texture, ROWS_PER_LINE rows a
texture line, for the compute passes to read with texelFetch (shaders/texel_rows.glsl).

Why a texture and not a storage buffer: Mesa's llvmpipe loads a storage buffer's floats one lane
and one float at a time, where a texel fetch gathers four floats of every lane at once; reading
the splats, their SH-3 colours and skins this way shortens the prepare pass by about half on 2 cores."""

from __future__ import annotations

import moderngl
import numpy as np

from drive_core.errors import DriveValueError

ROWS_PER_LINE = 1024  # rows on one texture line (shaders/texel_rows.glsl)


class TexelRows:
    """An (N, F) float32 table as a texture of ceil(N / ROWS_PER_LINE) lines, each row
    ceil(F / 4) texels (zero padded); its contents undefined until written."""

    def __init__(self, ctx: moderngl.Context, count: int, floats: int):
        if count < 1 or floats < 1:
            raise DriveValueError(f"a texel table needs rows and floats, got {count} x {floats}")
        self.count, self.floats = count, floats
        self.texels = -(-floats // 4)
        lines = -(-count // ROWS_PER_LINE)
        limit = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
        if lines > limit or ROWS_PER_LINE * self.texels > limit:
            raise DriveValueError(f"{count} rows of {floats} floats do not fit this GL's "
                                  f"{limit}-texel textures (at most {limit * ROWS_PER_LINE} rows)")
        self.texture = ctx.texture((ROWS_PER_LINE * self.texels, lines), 4, dtype="f4")
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)

    @classmethod
    def of(cls, ctx: moderngl.Context, rows: np.ndarray) -> TexelRows:
        """A table holding rows (N, F)."""
        rows = np.asarray(rows, dtype=np.float32)
        if rows.ndim != 2:
            raise DriveValueError(f"a texel table needs (N, F) rows, got {rows.shape}")
        table = cls(ctx, *rows.shape)
        table.write(rows)
        return table

    @property
    def nbytes(self) -> int:
        """Bytes of the whole texture: a buffer `copy_from` copies is this long (padding rows included)."""
        return self.texture.width * self.texture.height * 16

    def write(self, rows: np.ndarray) -> None:
        """Replace every row: rows (N, F) of the table's shape."""
        rows = np.asarray(rows, dtype=np.float32)
        if rows.shape != (self.count, self.floats):
            raise DriveValueError(f"table rows must be {(self.count, self.floats)}, got {rows.shape}")
        padded = np.zeros((self.texture.height * ROWS_PER_LINE, 4 * self.texels), dtype=np.float32)
        padded[:self.count, :self.floats] = rows
        self.texture.write(padded.tobytes())

    def copy_from(self, buffer: moderngl.Buffer) -> None:
        """Copy a GPU buffer of `nbytes` bytes, rows of 4 * texels floats, into the table."""
        self.texture.write(buffer)

    def use(self, location: int) -> None:
        self.texture.use(location=location)

    def release(self) -> None:
        self.texture.release()

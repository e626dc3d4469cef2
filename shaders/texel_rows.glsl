// Read a table of rows kept in an RGBA32F texture (drive_core/render/texel_rows.py):
// ROWS_PER_LINE rows a texture line, each row `texels` texels.

#define ROWS_PER_LINE 1024u

// Texel k of a row.
vec4 row_texel(sampler2D table, uint row, uint texels, uint k) {
    return texelFetch(table, ivec2((row % ROWS_PER_LINE) * texels + k, row / ROWS_PER_LINE), 0);
}

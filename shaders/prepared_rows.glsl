// The prepared splats as the passes after the sort read them: prepare.comp's PreparedSplat rows,
// copied from its buffer into texel rows (texel_rows.glsl), one splat's in four texels.

#include "texel_rows.glsl"

uniform sampler2D u_prepared;

PreparedSplat prepared_splat(uint splat) {
    return PreparedSplat(row_texel(u_prepared, splat, 4u, 0u), row_texel(u_prepared, splat, 4u, 1u),
                         row_texel(u_prepared, splat, 4u, 2u), row_texel(u_prepared, splat, 4u, 3u));
}

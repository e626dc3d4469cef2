#version 430
// Between draw chunks: which TILE x TILE pixel tiles of the accumulation are opaque everywhere
// (alpha >= u_opaque in each of their pixels inside the image), so the draw can drop the splats
// whose 3-sigma square lies on opaque tiles only (splat_draw.glsl). One invocation a tile; tiles
// outside the rectangle the splats cover are not opaque.

layout(local_size_x = 8, local_size_y = 8) in;

#include "splat_layout.glsl"
SCREEN_BOUNDS_BUFFER(9);
layout(r8ui, binding = 0) writeonly uniform uimage2D u_opaque_tiles;  // a texel a tile: 1 opaque, 0 not

uniform sampler2D u_accumulation;
uniform ivec2 u_tiles;   // columns, rows
uniform float u_opaque;

void main() {
    ivec2 tile = ivec2(gl_GlobalInvocationID.xy);
    if (tile.x >= u_tiles.x || tile.y >= u_tiles.y) return;
    ivec2 size = textureSize(u_accumulation, 0);
    ivec2 lo = tile * TILE, hi = min(lo + TILE, size);  // pixels, y down
    bool opaque = lo.x >= bounds[0] && lo.y >= bounds[1] && hi.x <= bounds[2] && hi.y <= bounds[3];
    for (int y = lo.y; opaque && y < hi.y; ++y)
        for (int x = lo.x; opaque && x < hi.x; ++x)
            opaque = texelFetch(u_accumulation, ivec2(x, size.y - 1 - y), 0).a >= u_opaque;
    imageStore(u_opaque_tiles, tile, uvec4(opaque ? 1u : 0u));
}

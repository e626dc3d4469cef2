#version 430
// Before each draw chunk: write the chunk's indices in sorted order, two triangles of the
// prepared splat's 4 vertices, or for a splat whose drawn ellipse lies on opaque tiles only
// (opaque_tiles.comp: nothing behind them shows) six copies of one vertex, a degenerate triangle
// pair the rasteriser drops at once. Dispatched indirectly with the chunk's group count
// (draw_chunks.comp). A frame drawn in one chunk goes back to front instead, straight onto the
// caller's framebuffer.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"

struct DrawElementsCommand {
    uint count; uint instances; uint first_index; int base_vertex; uint base_instance;
};

layout(std430, binding = 2) readonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 4) readonly buffer Order { uint order[]; };                   // sorted splat indices
layout(std430, binding = 7) readonly buffer Chunks { DrawElementsCommand chunks[]; };
layout(std430, binding = 11) readonly buffer OpaqueTiles { uint opaque_tiles[]; };     // (rows, columns)
layout(std430, binding = 12) writeonly buffer Indices { uint indices[]; };             // 6 a sorted splat

uniform uint u_chunk;
uniform bool u_reverse;   // one chunk drawn back to front: sorted position i goes to slot count-1-i
uniform bool u_cull;      // opaque_tiles is up to date (not before the first chunk)
uniform vec2 u_viewport;
uniform ivec2 u_tiles;    // columns, rows of TILE x TILE pixels

// Whether every tile that the splat's drawn ellipse can reach (the disc of its major semi-axis,
// where α >= 1/255) is opaque; discs over more than MAX_CULL_TILES tiles' square are drawn
// without looking.
bool hidden(vec2 center, float reach) {
    ivec2 lo = ivec2(max(center - reach, vec2(0.0))) / TILE;
    ivec2 hi = min(ivec2(min(center + reach, u_viewport - 1.0)) / TILE, u_tiles - 1);
    if ((hi.x - lo.x + 1) * (hi.y - lo.y + 1) > MAX_CULL_TILES) return false;
    for (int y = lo.y; y <= hi.y; ++y)
        for (int x = lo.x; x <= hi.x; ++x) {
            vec2 nearest = clamp(center, vec2(x, y) * float(TILE), vec2(x + 1, y + 1) * float(TILE));
            if (distance(nearest, center) <= reach && opaque_tiles[y * u_tiles.x + x] == 0u) return false;
        }
    return true;
}

void main() {
    uint first = chunks[u_chunk].first_index / 6u;
    uint i = first + gl_GlobalInvocationID.x;
    if (gl_GlobalInvocationID.x >= chunks[u_chunk].count / 6u) return;
    uint splat = order[i];
    uint base = 6u * (u_reverse ? chunks[u_chunk].count / 6u - 1u - gl_GlobalInvocationID.x : i);
    if (u_cull && hidden(prepared[splat].center_depth_radius.xy, length(prepared[splat].major_axis.xy))) {
        for (uint k = 0u; k < 6u; ++k) indices[base + k] = 4u * order[first];
        return;
    }
    uint v = 4u * splat;
    indices[base] = v; indices[base + 1u] = v + 1u; indices[base + 2u] = v + 2u;
    indices[base + 3u] = v + 2u; indices[base + 4u] = v + 1u; indices[base + 5u] = v + 3u;
}

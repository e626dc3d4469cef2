#version 430
// Before each draw chunk after the first: write the chunk's indices, two triangles of each sorted
// splat's 4 vertices, or for a splat whose drawn ellipse lies on opaque tiles only
// (opaque_tiles.comp: nothing behind them shows) six copies of one vertex, a degenerate triangle
// pair the rasteriser drops at once; and the vertices of each splat kept: its quad's corners, or
// where the tiles it reaches that are not opaque make a smaller rectangle, that rectangle's
// (splat_draw.glsl drops what lies outside the quad). Dispatched indirectly with the chunk's
// group count (draw_chunks.comp).

layout(local_size_x = 128) in;

#include "splat_layout.glsl"
#include "prepared_rows.glsl"

layout(std430, binding = 4) readonly buffer Order { uint order[]; };                   // near to far
layout(std430, binding = 6) writeonly buffer Vertices { QuadVertex vertices[]; };      // 4 a sorted splat
layout(std430, binding = 7) readonly buffer Chunks { DrawElementsCommand chunks[]; };
layout(std430, binding = 12) writeonly buffer Indices { uint indices[]; };             // 6 a sorted splat

uniform usampler2D u_opaque_tiles;  // a texel a tile, 1 where opaque (opaque_tiles.comp)
uniform uint u_chunk;
uniform vec2 u_viewport;
uniform ivec2 u_tiles;    // columns, rows of TILE x TILE pixels

// The pixel rectangle (x0, y0, x1, y1) of the tiles that the splat's drawn ellipse can reach
// (the disc of its major semi-axis, where α >= 1/255) and that are not opaque: empty when every
// one is (the splat is hidden), the disc's whole square when its square spans more than
// MAX_CULL_TILES tiles (not looked at).
vec4 open_rect(vec2 center, float reach) {
    vec2 square_lo = max(center - reach, vec2(0.0)), square_hi = min(center + reach, u_viewport);
    ivec2 lo = ivec2(square_lo) / TILE;
    ivec2 hi = min(ivec2(min(center + reach, u_viewport - 1.0)) / TILE, u_tiles - 1);
    if ((hi.x - lo.x + 1) * (hi.y - lo.y + 1) > MAX_CULL_TILES) return vec4(square_lo, square_hi);
    vec4 rect = vec4(u_viewport, 0.0, 0.0);
    for (int y = lo.y; y <= hi.y; ++y)
        for (int x = lo.x; x <= hi.x; ++x) {
            vec2 tile_lo = vec2(x, y) * float(TILE), tile_hi = tile_lo + float(TILE);
            if (distance(clamp(center, tile_lo, tile_hi), center) <= reach && texelFetch(u_opaque_tiles, ivec2(x, y), 0).r == 0u)
                rect = vec4(min(rect.xy, tile_lo), max(rect.zw, tile_hi));
        }
    return vec4(max(rect.xy, square_lo), min(rect.zw, square_hi));
}

void main() {
    uint first = chunks[u_chunk].first_index / 6u;
    uint i = first + gl_GlobalInvocationID.x;
    if (gl_GlobalInvocationID.x >= chunks[u_chunk].count / 6u) return;
    uint base = 6u * i;
    PreparedSplat p = prepared_splat(order[i]);
    vec2 center = p.center_depth_radius.xy, major = p.major_axis.xy;
    vec4 clip = open_rect(center, length(major));
    if (!(clip.x < clip.z && clip.y < clip.w)) {  // hidden: vertex 0 is the first chunk's, written
        for (uint k = 0u; k < 6u; ++k) indices[base + k] = 0u;
        return;
    }
    uint v = 4u * i;
    vec2 clip_size = clip.zw - clip.xy;
    if (clip_size.x * clip_size.y < 4.0 * length(major) * p.color_minor.w) {
        // the part of the quad not behind opaque tiles, as an axis-aligned rectangle
        vec2 minor = minor_axis(p);
        vec4 color = vec4(p.color_minor.rgb, p.conic_opacity.w);
        for (uint c = 0u; c < 4u; ++c) {
            vec2 pixel = mix(clip.xy, clip.zw, vec2(float(c & 1u), float(c >> 1u)));
            vec2 offset = pixel - center;
            vec2 axes = vec2(dot(offset, major) / dot(major, major), dot(offset, minor) / dot(minor, minor));
            vertices[v + c] = QuadVertex(vec4(clip_position(pixel, u_viewport), axes * p.major_axis.z), color);
        }
    } else {
        for (uint c = 0u; c < 4u; ++c) vertices[v + c] = quad_corner(p, c, u_viewport);
    }
    indices[base] = v; indices[base + 1u] = v + 1u; indices[base + 2u] = v + 2u;
    indices[base + 3u] = v + 2u; indices[base + 4u] = v + 1u; indices[base + 5u] = v + 3u;
}

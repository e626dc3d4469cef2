#version 430
// Between sort and draw: the 4 corners of each visible splat's quad, in draw order, as the
// vertices splat_draw.glsl draws: every splat far to near for a frame drawn in one chunk back to
// front; near to far for a frame drawn front to back, where only the first chunk's are written
// here (cull_chunk.comp writes those of the chunks after it that are not hidden). The corner
// arithmetic runs here, on every core the compute threads have, rather than in the vertex stage,
// which a CPU rasteriser (llvmpipe) runs on the one thread that issues the draw.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"
#include "prepared_rows.glsl"

layout(std430, binding = 4) readonly buffer Order { uint order[]; };  // sorted splat indices, near to far
DRAW_COMMAND_BUFFER(5);                                                // instance_count = visible
layout(std430, binding = 6) writeonly buffer Vertices { QuadVertex vertices[]; };  // 4 a sorted splat
layout(std430, binding = 7) readonly buffer Chunks { DrawElementsCommand chunks[]; };  // draw_chunks.comp

uniform bool u_reverse;       // far to near (one back-to-front chunk)
uniform bool u_first_chunk;   // only the splats of the first of the draw chunks
uniform vec2 u_viewport;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= instance_count || (u_first_chunk && i >= chunks[0].count / 6u)) return;
    PreparedSplat p = prepared_splat(order[i]);
    uint base = 4u * (u_reverse ? instance_count - 1u - i : i);
    for (uint c = 0u; c < 4u; ++c) vertices[base + c] = quad_corner(p, c, u_viewport);
}

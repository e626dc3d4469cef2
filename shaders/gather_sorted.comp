#version 430
// Between sort and draw: copy the prepared splats into draw order, so the draw (and the culling
// between its chunks) reads them sequentially: near to far, or far to near for a frame drawn in
// one chunk back to front.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"

layout(std430, binding = 2) readonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 4) readonly buffer Order { uint order[]; };  // sorted splat indices
DRAW_COMMAND_BUFFER(5);                                                // instance_count = visible
layout(std430, binding = 6) writeonly buffer Sorted { PreparedSplat sorted_splats[]; };

uniform bool u_reverse;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= instance_count) return;
    sorted_splats[u_reverse ? instance_count - 1u - i : i] = prepared[order[i]];
}

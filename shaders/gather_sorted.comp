#version 430
// Between sort and draw: copy the prepared splats into draw order, so the draw stage reads them
// as instanced vertex attributes (sequential) instead of indexing a buffer per vertex.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"

layout(std430, binding = 2) readonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 4) readonly buffer Order { uint order[]; };  // sorted splat indices
DRAW_COMMAND_BUFFER(5);                                                // instance_count = visible
layout(std430, binding = 6) writeonly buffer Sorted { PreparedSplat sorted_splats[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= instance_count) return;
    sorted_splats[i] = prepared[order[i]];
}

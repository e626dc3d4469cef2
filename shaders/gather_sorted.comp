#version 430
// Between sort and draw: copy the prepared splats into draw order (so the draw reads them
// sequentially) and write the indexed draw's element count, 6 per visible splat.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"

layout(std430, binding = 2) readonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 4) readonly buffer Order { uint order[]; };  // sorted splat indices
DRAW_COMMAND_BUFFER(5);                                                // instance_count = visible
layout(std430, binding = 6) writeonly buffer Sorted { PreparedSplat sorted_splats[]; };
layout(std430, binding = 7) writeonly buffer DrawElements {  // glDrawElementsIndirect command
    uint element_count; uint element_instances; uint first_index; int base_vertex; uint element_base_instance;
};

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i == 0u) {
        element_count = 6u * instance_count;
        element_instances = 1u;
        first_index = 0u;
        base_vertex = 0;
        element_base_instance = 0u;
    }
    if (i >= instance_count) return;
    sorted_splats[i] = prepared[order[i]];
}

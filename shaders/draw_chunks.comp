#version 430
// Between sort and draw, one workgroup: split the sorted splats into u_chunks consecutive ranges
// (draw commands, 6 indices a splat) so the draw can stop pixels that became opaque in between,
// each chunk's range again into u_parts consecutive draw commands (drawn with a flush between
// them, see DRAW_PARTS in splat_renderer.py), and write the group count of each chunk's
// cull_chunk.comp dispatch.

layout(local_size_x = 64) in;

#include "splat_layout.glsl"

DRAW_COMMAND_BUFFER(5);  // instance_count = visible
layout(std430, binding = 7) writeonly buffer Chunks { DrawElementsCommand chunks[]; };
layout(std430, binding = 8) writeonly buffer ChunkGroups { uvec4 chunk_groups[]; };
layout(std430, binding = 10) writeonly buffer Parts { DrawElementsCommand parts[]; };  // u_parts a chunk

uniform uint u_chunks;         // at most local_size_x
uniform float u_chunk_growth;  // > 1: each chunk this many times longer than the one before
uniform uint u_parts;          // draw commands a chunk is split into

// First sorted splat of chunk c: chunks grow geometrically from the front, where pixels become
// opaque soonest, to the back.
uint chunk_start(uint c, uint visible) {
    if (c >= u_chunks) return visible;
    float t = (pow(u_chunk_growth, float(c)) - 1.0) / (pow(u_chunk_growth, float(u_chunks)) - 1.0);
    return min(visible, uint(t * float(visible)));
}

void main() {
    uint c = gl_LocalInvocationID.x;
    if (c >= u_chunks) return;
    uint start = chunk_start(c, instance_count);
    uint count = chunk_start(c + 1u, instance_count) - start;
    chunks[c] = DrawElementsCommand(6u * count, 1u, 6u * start, 0, 0u);
    for (uint p = 0u; p < u_parts; ++p) {
        uint a = start + count * p / u_parts, b = start + count * (p + 1u) / u_parts;
        parts[c * u_parts + p] = DrawElementsCommand(6u * (b - a), 1u, 6u * a, 0, 0u);
    }
    chunk_groups[c] = uvec4((count + 127u) / 128u, 1u, 1u, 0u);
}

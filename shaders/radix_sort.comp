#version 430
// Stage 2: stable LSD radix sort of (key, value) pairs, RADIX_BITS a pass. Define HISTOGRAM or
// SCATTER; between them prefix_scan.comp scans the histogram. Each invocation owns a tile of
// TILE consecutive elements and walks it serially, so ranks within a tile need no barriers and
// the sort is stable. The element count is uint #1 of a draw-command-shaped buffer.
// CPU twin: numpy.argsort(keys, kind="stable").

#define RADIX (1u << RADIX_BITS)

layout(local_size_x = 64) in;

#include "splat_layout.glsl"
DRAW_COMMAND_BUFFER(5);

layout(std430, binding = 9) buffer Histogram { uint hist[]; };    // (RADIX, tiles), digit-major
layout(std430, binding = 11) readonly buffer KeysIn { uint keys_in[]; };
layout(std430, binding = 12) readonly buffer ValuesIn { uint values_in[]; };
layout(std430, binding = 13) writeonly buffer KeysOut { uint keys_out[]; };
layout(std430, binding = 14) writeonly buffer ValuesOut { uint values_out[]; };

uniform uint u_shift;       // bit offset of this pass's digit
uniform uint u_tiles;       // number of tiles (histogram columns)

void main() {
    uint tile = gl_GlobalInvocationID.x;
    if (tile >= u_tiles) return;
    uint count = instance_count;
    uint begin = min(tile * uint(TILE), count);
    uint end = min(begin + uint(TILE), count);
#ifdef HISTOGRAM
    uint counts[RADIX];
    for (uint d = 0u; d < RADIX; ++d) counts[d] = 0u;
    for (uint e = begin; e < end; ++e) counts[(keys_in[e] >> u_shift) & (RADIX - 1u)] += 1u;
    for (uint d = 0u; d < RADIX; ++d) hist[d * u_tiles + tile] = counts[d];
#else
    uint offsets[RADIX];
    for (uint d = 0u; d < RADIX; ++d) offsets[d] = hist[d * u_tiles + tile];
    for (uint e = begin; e < end; ++e) {
        uint key = keys_in[e];
        uint d = (key >> u_shift) & (RADIX - 1u);
        uint dst = offsets[d];
        offsets[d] = dst + 1u;
        keys_out[dst] = key;
        values_out[dst] = values_in[e];
    }
#endif
}

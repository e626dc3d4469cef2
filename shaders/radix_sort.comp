#version 430
// Stage 2: stable LSD radix sort of (key, value) pairs, RADIX_BITS a pass. Define exactly one of
// HISTOGRAM, SCAN_BLOCKS, SCAN_TOP, SCAN_APPLY, SCATTER. Each invocation owns a tile of TILE
// consecutive elements and walks it serially, so ranks within a tile need no barriers and the
// sort is stable. The element count comes from the draw command prepare.comp filled.
// CPU twin: numpy.argsort(keys, kind="stable").

#define RADIX (1u << RADIX_BITS)

layout(local_size_x = 64) in;

#include "splat_layout.glsl"
DRAW_COMMAND_BUFFER(5);

layout(std430, binding = 9) buffer Histogram { uint hist[]; };    // (RADIX, tiles), digit-major
layout(std430, binding = 10) buffer BlockSums { uint block_sums[]; };
layout(std430, binding = 11) readonly buffer KeysIn { uint keys_in[]; };
layout(std430, binding = 12) readonly buffer ValuesIn { uint values_in[]; };
layout(std430, binding = 13) writeonly buffer KeysOut { uint keys_out[]; };
layout(std430, binding = 14) writeonly buffer ValuesOut { uint values_out[]; };

uniform uint u_shift;       // bit offset of this pass's digit
uniform uint u_tiles;       // number of tiles (histogram columns)
uniform uint u_blocks;      // number of scan blocks of SCAN_BLOCK histogram entries

#if defined(HISTOGRAM) || defined(SCATTER)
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
#endif

#ifdef SCAN_BLOCKS
// Sum each block of SCAN_BLOCK histogram entries.
void main() {
    uint block = gl_GlobalInvocationID.x;
    if (block >= u_blocks) return;
    uint total = RADIX * u_tiles;
    uint sum = 0u;
    for (uint e = block * uint(SCAN_BLOCK); e < min((block + 1u) * uint(SCAN_BLOCK), total); ++e) sum += hist[e];
    block_sums[block] = sum;
}
#endif

#ifdef SCAN_TOP
// Exclusive scan of the block sums by one workgroup, in chunks of 64 with a running carry.
shared uint partial[64];
void main() {
    uint lane = gl_LocalInvocationID.x;
    uint carry = 0u;
    for (uint base = 0u; base < u_blocks; base += 64u) {
        uint idx = base + lane;
        uint value = idx < u_blocks ? block_sums[idx] : 0u;
        partial[lane] = value;
        barrier();
        for (uint stride = 1u; stride < 64u; stride <<= 1u) {
            uint add = lane >= stride ? partial[lane - stride] : 0u;
            barrier();
            partial[lane] += add;
            barrier();
        }
        if (idx < u_blocks) block_sums[idx] = carry + partial[lane] - value;
        carry += partial[63];
        barrier();
    }
}
#endif

#ifdef SCAN_APPLY
// Turn each block into an exclusive prefix sum, offset by the scanned block sum.
void main() {
    uint block = gl_GlobalInvocationID.x;
    if (block >= u_blocks) return;
    uint total = RADIX * u_tiles;
    uint running = block_sums[block];
    for (uint e = block * uint(SCAN_BLOCK); e < min((block + 1u) * uint(SCAN_BLOCK), total); ++e) {
        uint value = hist[e];
        hist[e] = running;
        running += value;
    }
}
#endif

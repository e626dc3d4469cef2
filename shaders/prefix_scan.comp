#version 430
// Exclusive prefix sum of u_length uints in place, in three stages (define exactly one):
// SCAN_BLOCKS sums each block of SCAN_BLOCK entries, SCAN_TOP scans the block sums in one
// workgroup, SCAN_APPLY rewrites each block as its exclusive prefix plus the block offset.
// CPU twin: numpy.cumsum(data) - data.

layout(local_size_x = 64) in;

layout(std430, binding = 9) buffer Data { uint data[]; };
layout(std430, binding = 10) buffer BlockSums { uint block_sums[]; };

uniform uint u_length;
uniform uint u_blocks;  // ceil(u_length / SCAN_BLOCK)

#ifdef SCAN_BLOCKS
void main() {
    uint block = gl_GlobalInvocationID.x;
    if (block >= u_blocks) return;
    uint sum = 0u;
    for (uint e = block * uint(SCAN_BLOCK); e < min((block + 1u) * uint(SCAN_BLOCK), u_length); ++e) sum += data[e];
    block_sums[block] = sum;
}
#endif

#ifdef SCAN_TOP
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
void main() {
    uint block = gl_GlobalInvocationID.x;
    if (block >= u_blocks) return;
    uint running = block_sums[block];
    for (uint e = block * uint(SCAN_BLOCK); e < min((block + 1u) * uint(SCAN_BLOCK), u_length); ++e) {
        uint value = data[e];
        data[e] = running;
        running += value;
    }
}
#endif

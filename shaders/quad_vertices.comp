#version 430
// Between sort and draw: the 4 corners of each visible splat's quad, in draw order (near to far, or
// far to near for a frame drawn in one chunk back to front), as the vertices splat_draw.glsl
// draws. The corner arithmetic runs here, on every core the compute threads have, rather than in
// the vertex stage, which a CPU rasteriser (llvmpipe) runs on the one thread that issues the draw.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"

layout(std430, binding = 2) readonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 4) readonly buffer Order { uint order[]; };  // sorted splat indices, near to far
DRAW_COMMAND_BUFFER(5);                                                // instance_count = visible
layout(std430, binding = 6) writeonly buffer Vertices { QuadVertex vertices[]; };  // 4 a sorted splat

uniform bool u_reverse;
uniform vec2 u_viewport;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= instance_count) return;
    PreparedSplat p = prepared[order[i]];
    uint base = 4u * (u_reverse ? instance_count - 1u - i : i);
    // The quad spans k standard deviations along each principal axis of the 2D covariance, where
    // the conic is diagonal: dᵀ C d = |(u/σ_major, v/σ_minor)|² (k from prepare.comp).
    vec2 major = p.major_axis.xy;
    vec2 minor = normalize(vec2(-major.y, major.x)) * p.color_minor.w;
    vec4 color = vec4(p.color_minor.rgb, p.conic_opacity.w);
    for (uint c = 0u; c < 4u; ++c) {
        vec2 corner = vec2(float(c & 1u), float(c >> 1u)) * 2.0 - 1.0;
        vec2 pixel = p.center_depth_radius.xy + corner.x * major + corner.y * minor;
        vertices[base + c] = QuadVertex(vec4(clip_position(pixel, u_viewport), corner * p.major_axis.z), color);
    }
}

#version 430
// Stage 3: one quad (4 vertices, 6 indices) per sorted splat (gather_sorted.comp), in one indexed
// draw a chunk (draw_chunks.comp wrote the chunks' commands; cull_chunk.comp the indices of the
// chunks after the first, fixed quads otherwise); premultiplied front-to-back blending (C += (1 - A)·α·c, A += (1 - A)·α) into the
// accumulation target, whose depth buffer rejects pixels that are already opaque
// (splat_resolve.glsl); splats hidden behind opaque tiles have degenerate indices
// (cull_chunk.comp). Indexed draws instead of instancing: CPU rasterisers (llvmpipe) pay a
// fixed cost per instance that this avoids.
// Define VERTEX_SHADER or FRAGMENT_SHADER, and CLIPPED for the chunks after the first.

#ifdef VERTEX_SHADER
#include "splat_layout.glsl"
layout(std430, binding = 6) readonly buffer Sorted { PreparedSplat sorted_splats[]; };  // draw order
layout(std430, binding = 13) readonly buffer Clips { vec4 clips[]; };  // x0 y0 x1 y1 px, a sorted splat

uniform vec2 u_viewport;

out vec2 v_axes;            // offset from the centre in standard deviations along the principal axes
flat out vec4 v_color;      // rgb, opacity
#ifdef CLIPPED
flat out float v_extent;    // the quad's half-size in standard deviations (k)
#endif

void main() {
    PreparedSplat p = sorted_splats[gl_VertexID >> 2];
    int c = gl_VertexID & 3;
    vec2 corner = vec2(float(c & 1), float(c >> 1)) * 2.0 - 1.0;
    vec2 major = p.major_axis.xy;
    vec2 minor = normalize(vec2(-major.y, major.x)) * p.color_minor.w;
    vec2 offset = corner.x * major + corner.y * minor;
    vec2 axes = corner;
#ifdef CLIPPED  // a chunk cull_chunk.comp culled: clips hold the rectangles
    vec4 clip = clips[gl_VertexID >> 2];
    vec2 clip_size = clip.zw - clip.xy;
    if (clip_size.x * clip_size.y < 4.0 * length(major) * p.color_minor.w) {
        // the part of the quad not behind opaque tiles, as an axis-aligned rectangle; the fragment
        // shader drops what lies outside the quad
        offset = mix(clip.xy, clip.zw, vec2(float(c & 1), float(c >> 1))) - p.center_depth_radius.xy;
        axes = vec2(dot(offset, major) / dot(major, major), dot(offset, minor) / dot(minor, minor));
    }
    v_extent = p.major_axis.z;
#endif
    vec2 pixel = p.center_depth_radius.xy + offset;
    // depth 0.5: behind the opaque marks (depth 0), in front of the cleared depth (1)
    gl_Position = vec4(2.0 * pixel.x / u_viewport.x - 1.0, 1.0 - 2.0 * pixel.y / u_viewport.y, 0.0, 1.0);
    // The quad spans k standard deviations along each principal axis of the 2D covariance, where
    // the conic is diagonal: dᵀ C d = |(u/σ_major, v/σ_minor)|² (k from prepare.comp).
    v_axes = axes * p.major_axis.z;
    v_color = vec4(p.color_minor.rgb, p.conic_opacity.w);
}
#endif

#ifdef FRAGMENT_SHADER
in vec2 v_axes;
flat in vec4 v_color;
#ifdef CLIPPED
flat in float v_extent;
#endif
out vec4 frag_color;

void main() {
#ifdef CLIPPED
    if (max(abs(v_axes.x), abs(v_axes.y)) > v_extent) discard;  // outside the quad
#endif
    float power = -0.5 * dot(v_axes, v_axes);
    float alpha = min(0.99, v_color.a * exp(power));
    if (alpha < 1.0 / 255.0) discard;
    frag_color = vec4(v_color.rgb * alpha, alpha);
}
#endif

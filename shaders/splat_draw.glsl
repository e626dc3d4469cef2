#version 430
// Stage 3: one quad (4 vertices, 6 indices) per sorted splat, its corners written by
// quad_vertices.comp (cull_chunk.comp those of the chunks after the first); one indexed draw a
// chunk (draw_chunks.comp wrote the chunks' commands; cull_chunk.comp the indices of the chunks
// after the first, fixed quads otherwise); premultiplied front-to-back blending
// (C += (1 - A)·α·c, A += (1 - A)·α) into the accumulation target, whose depth buffer rejects
// pixels that are already opaque (splat_resolve.glsl); splats hidden behind opaque tiles have
// degenerate indices (cull_chunk.comp). Indexed draws instead of instancing: CPU rasterisers
// (llvmpipe) pay a fixed cost per instance that this avoids.
// Define VERTEX_SHADER or FRAGMENT_SHADER.

#ifdef VERTEX_SHADER
layout(location = 0) in vec4 in_position_axes;  // QuadVertex (splat_layout.glsl)
layout(location = 1) in vec4 in_color;

noperspective out vec2 v_axes;  // offset from the centre in σ along the principal axes (w = 1: linear)
flat out vec4 v_color;      // rgb, opacity

void main() {
    // depth 0.5: behind the opaque marks (depth 0), in front of the cleared depth (1)
    gl_Position = vec4(in_position_axes.xy, 0.0, 1.0);
    v_axes = in_position_axes.zw;
    v_color = in_color;
}
#endif

#ifdef FRAGMENT_SHADER
#include "splat_layout.glsl"
noperspective in vec2 v_axes;
flat in vec4 v_color;
out vec4 frag_color;

void main() {
    // Outside the quad, which a clipped quad's rectangle (cull_chunk.comp) can reach: beyond
    // MAX_EXTENT σ along an axis, or beyond a smaller extent k, where alpha < 1/255 (prepare.comp).
    if (max(abs(v_axes.x), abs(v_axes.y)) > MAX_EXTENT) discard;
    float power = -0.5 * dot(v_axes, v_axes);
    float alpha = min(0.99, v_color.a * exp(power));
    if (alpha < 1.0 / 255.0) discard;
    frag_color = vec4(v_color.rgb * alpha, alpha);
}
#endif

#version 430
// Passes over the rectangle the splats cover (SCREEN_BOUNDS_BUFFER, from prepare.comp) that read
// or write the front-to-back accumulation texture (premultiplied rgb, alpha A):
// CLEAR: before the draw, A = 0 and no mark (depth 1) there (the passes never look outside);
// MARK: between draw chunks, write depth 0 where A >= u_opaque, so the next chunks' fragments
//       there fail the depth test before shading (the remaining transmittance 1 - A is below
//       1 - u_opaque);
// COMPOSITE: at the end, blend the accumulation over the caller's framebuffer with
//       (ONE, ONE_MINUS_SRC_ALPHA): dst = C + (1 - A)·dst, what back-to-front blending onto dst gives.
// Define VERTEX_SHADER or FRAGMENT_SHADER, and CLEAR, MARK or COMPOSITE.

#ifdef VERTEX_SHADER
#include "splat_layout.glsl"
SCREEN_BOUNDS_BUFFER(9);

uniform vec2 u_viewport;

out vec2 v_texel;  // accumulation texel coordinates (x right, y up)

void main() {
    int c = gl_VertexID & 3;  // triangle strip
    vec2 lo = vec2(bounds[0], bounds[1]), hi = vec2(bounds[2], bounds[3]);
    vec2 pixel = lo.x <= hi.x ? mix(lo, hi, vec2(float(c & 1), float(c >> 1))) : vec2(0.0);
    v_texel = vec2(pixel.x, u_viewport.y - pixel.y);
#ifdef CLEAR
    const float depth = 1.0;   // window depth 1: nothing opaque
#else
    const float depth = -1.0;  // window depth 0: the opaque mark
#endif
    gl_Position = vec4(2.0 * pixel.x / u_viewport.x - 1.0, 1.0 - 2.0 * pixel.y / u_viewport.y, depth, 1.0);
}
#endif

#ifdef FRAGMENT_SHADER
in vec2 v_texel;
uniform sampler2D u_accumulation;

#if defined(CLEAR)
out vec4 frag_color;

void main() {
    frag_color = vec4(0.0);
}
#elif defined(MARK)
uniform float u_opaque;

void main() {
    if (texelFetch(u_accumulation, ivec2(v_texel), 0).a < u_opaque) discard;
}
#else
out vec4 frag_color;

void main() {
    frag_color = texelFetch(u_accumulation, ivec2(v_texel), 0);
}
#endif
#endif

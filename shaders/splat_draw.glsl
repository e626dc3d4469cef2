#version 430
// Stage 3: one instanced quad per sorted, prepared splat (gather_sorted.comp put them in draw
// order); premultiplied back-to-front blending.
// Define VERTEX_SHADER or FRAGMENT_SHADER.

#ifdef VERTEX_SHADER
// One PreparedSplat (shaders/splat_layout.glsl) per instance, already in draw order.
in vec4 a_center_depth_radius;
in vec4 a_conic_opacity;
in vec4 a_color_minor;
in vec4 a_major_axis;

uniform vec2 u_viewport;

out vec2 v_offset;          // pixel offset from the splat centre
flat out vec3 v_conic;
flat out vec4 v_color;      // rgb, opacity

void main() {
    vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
    vec2 major = a_major_axis.xy;
    vec2 minor = normalize(vec2(-major.y, major.x)) * a_color_minor.w;
    v_offset = corner.x * major + corner.y * minor;
    vec2 pixel = a_center_depth_radius.xy + v_offset;
    gl_Position = vec4(2.0 * pixel.x / u_viewport.x - 1.0, 1.0 - 2.0 * pixel.y / u_viewport.y, 0.0, 1.0);
    v_conic = a_conic_opacity.xyz;
    v_color = vec4(a_color_minor.rgb, a_conic_opacity.w);
}
#endif

#ifdef FRAGMENT_SHADER
in vec2 v_offset;
flat in vec3 v_conic;
flat in vec4 v_color;
out vec4 frag_color;

void main() {
    vec2 d = v_offset;
    float power = -0.5 * (v_conic.x * d.x * d.x + v_conic.z * d.y * d.y) - v_conic.y * d.x * d.y;
    float alpha = min(0.99, v_color.a * exp(power));
    if (alpha < 1.0 / 255.0) discard;
    frag_color = vec4(v_color.rgb * alpha, alpha);
}
#endif

#version 430
#ifdef VERTEX_SHADER
in vec4 in_pos_axes;
in vec4 in_color;
out vec2 v_axes;
flat out vec4 v_color;
void main() {
    gl_Position = vec4(in_pos_axes.xy, 0.0, 1.0);
    v_axes = in_pos_axes.zw;
    v_color = in_color;
}
#endif
#ifdef FRAGMENT_SHADER
in vec2 v_axes;
flat in vec4 v_color;
out vec4 frag_color;
void main() {
    float power = -0.5 * dot(v_axes, v_axes);
    float alpha = min(0.99, v_color.a * exp(power));
    if (alpha < 1.0 / 255.0) discard;
    frag_color = vec4(v_color.rgb * alpha, alpha);
}
#endif

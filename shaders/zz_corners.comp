#version 430
layout(local_size_x = 128) in;
#include "splat_layout.glsl"
layout(std430, binding = 6) readonly buffer Sorted { PreparedSplat sorted_splats[]; };
DRAW_COMMAND_BUFFER(5);
layout(std430, binding = 14) writeonly buffer Corners { vec4 corners[]; };  // 2 a vertex
uniform vec2 u_viewport;
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= instance_count) return;
    PreparedSplat p = sorted_splats[i];
    vec2 major = p.major_axis.xy;
    vec2 minor = normalize(vec2(-major.y, major.x)) * p.color_minor.w;
    vec4 color = vec4(p.color_minor.rgb, p.conic_opacity.w);
    for (int c = 0; c < 4; ++c) {
        vec2 corner = vec2(float(c & 1), float(c >> 1)) * 2.0 - 1.0;
        vec2 pixel = p.center_depth_radius.xy + corner.x * major + corner.y * minor;
        corners[8u * i + 2u * uint(c)] = vec4(2.0 * pixel.x / u_viewport.x - 1.0, 1.0 - 2.0 * pixel.y / u_viewport.y, corner * p.major_axis.z);
        corners[8u * i + 2u * uint(c) + 1u] = color;
    }
}

"""The baseline our renderer is compared with: the approach of common Python OpenGL 3DGS
viewers. Everything per splat (covariance, projection, conic, SH colour) is computed in the
vertex shader, i.e. four times per splat; splats are sorted with numpy on the CPU every frame
and the order uploaded; quads are axis-aligned squares of radius ceil(3·sqrt(λmax)).

Benchmark only (not product code): it exists so bench/render.py can time it on the same
splats and cameras in the same run.
"""

from __future__ import annotations

import moderngl
import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.render.camera import Camera
from drive_core.render.shader_loader import set_uniforms

_VERTEX = """
#version 430
layout(std430, binding = 0) readonly buffer Splats { float data[]; };
layout(std430, binding = 1) readonly buffer Order { int order[]; };
uniform mat4 u_view;
uniform vec2 u_focal;
uniform vec2 u_viewport;
uniform vec3 u_camera_pos;
uniform int u_stride;
uniform int u_coeffs;
out vec3 v_color;
out float v_alpha;
out vec3 v_conic;
out vec2 v_offset;
const float C0 = 0.28209479177387814, C1 = 0.4886025119029199;
const float C2[5] = float[5](1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396);
const float C3[7] = float[7](-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154, -0.4570457994644658, 1.445305721320277, -0.5900435899266435);
vec3 sh(int base, int k) { int o = base + 11 + 3 * k; return vec3(data[o], data[o + 1], data[o + 2]); }
void main() {
    int base = order[gl_InstanceID] * u_stride;
    vec3 pos = vec3(data[base], data[base + 1], data[base + 2]);
    vec4 q = normalize(vec4(data[base + 3], data[base + 4], data[base + 5], data[base + 6]));
    vec3 s = vec3(data[base + 7], data[base + 8], data[base + 9]);
    float opacity = data[base + 10];
    float r = q.x, x = q.y, y = q.z, z = q.w;
    mat3 R = mat3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + r * z), 2.0 * (x * z - r * y),
                  2.0 * (x * y - r * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + r * x),
                  2.0 * (x * z + r * y), 2.0 * (y * z - r * x), 1.0 - 2.0 * (x * x + y * y));
    mat3 M = R * mat3(s.x, 0, 0, 0, s.y, 0, 0, 0, s.z);
    mat3 cov = M * transpose(M);
    vec3 t = (u_view * vec4(pos, 1.0)).xyz;
    float d = -t.z;
    mat3 J = mat3(u_focal.x / d, 0, 0, 0, -u_focal.y / d, 0, u_focal.x * t.x / (d * d), -u_focal.y * t.y / (d * d), 0);
    mat3 T = J * mat3(u_view);
    mat3 c2 = T * cov * transpose(T);
    float a = c2[0][0] + 0.3, b = c2[1][0], c = c2[1][1] + 0.3;
    float det = a * c - b * b;
    float mid = 0.5 * (a + c);
    float radius = ceil(3.0 * sqrt(mid + sqrt(max(0.1, mid * mid - det))));
    vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
    vec2 center = vec2(0.5 * u_viewport.x + u_focal.x * t.x / d, 0.5 * u_viewport.y - u_focal.y * t.y / d);
    v_offset = corner * radius;
    vec2 px = center + v_offset;
    gl_Position = d > 0.2 ? vec4(2.0 * px.x / u_viewport.x - 1.0, 1.0 - 2.0 * px.y / u_viewport.y, 0.0, 1.0) : vec4(-10.0);
    v_conic = vec3(c / det, -b / det, a / det);
    v_alpha = opacity;
    vec3 dir = normalize(pos - u_camera_pos);
    vec3 col = C0 * sh(base, 0);
    if (u_coeffs > 1) {
        float dx = dir.x, dy = dir.y, dz = dir.z;
        col += -C1 * dy * sh(base, 1) + C1 * dz * sh(base, 2) - C1 * dx * sh(base, 3);
        if (u_coeffs > 4) {
            float xx = dx * dx, yy = dy * dy, zz = dz * dz;
            col += C2[0] * dx * dy * sh(base, 4) + C2[1] * dy * dz * sh(base, 5) + C2[2] * (2.0 * zz - xx - yy) * sh(base, 6)
                 + C2[3] * dx * dz * sh(base, 7) + C2[4] * (xx - yy) * sh(base, 8);
            if (u_coeffs > 9) {
                col += C3[0] * dy * (3.0 * xx - yy) * sh(base, 9) + C3[1] * dx * dy * dz * sh(base, 10)
                     + C3[2] * dy * (4.0 * zz - xx - yy) * sh(base, 11) + C3[3] * dz * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh(base, 12)
                     + C3[4] * dx * (4.0 * zz - xx - yy) * sh(base, 13) + C3[5] * dz * (xx - yy) * sh(base, 14)
                     + C3[6] * dx * (xx - 3.0 * yy) * sh(base, 15);
            }
        }
    }
    v_color = max(col + 0.5, 0.0);
}
"""

_FRAGMENT = """
#version 430
in vec3 v_color;
in float v_alpha;
in vec3 v_conic;
in vec2 v_offset;
out vec4 frag;
void main() {
    vec2 d = v_offset;
    float power = -0.5 * (v_conic.x * d.x * d.x + v_conic.z * d.y * d.y) - v_conic.y * d.x * d.y;
    if (power > 0.0) discard;
    float alpha = min(0.99, v_alpha * exp(power));
    if (alpha < 1.0 / 255.0) discard;
    frag = vec4(v_color * alpha, alpha);
}
"""


class BaselineViewer:
    """Draws `g` into the bound framebuffer with the per-vertex, CPU-sorted method."""

    def __init__(self, ctx: moderngl.Context, g: Gaussians):
        self.ctx = ctx
        self.count = len(g)
        self.coeffs = g.sh.shape[1]
        rows = np.concatenate([g.means, g.unit_quats, g.scales, g.opacities[:, None], g.sh.reshape(len(g), -1)], axis=1)
        self.means = g.means.astype(np.float32)
        self.stride = rows.shape[1]
        self.splats = ctx.buffer(np.ascontiguousarray(rows, dtype=np.float32).tobytes())
        self.order = ctx.buffer(reserve=4 * self.count)
        self.program = ctx.program(vertex_shader=_VERTEX, fragment_shader=_FRAGMENT)
        self.vao = ctx.vertex_array(self.program, [])

    def render(self, camera: Camera) -> None:
        view = camera.view
        depth = -(self.means @ view[2, :3].astype(np.float32) + np.float32(view[2, 3]))
        self.order.write(np.argsort(-depth).astype(np.int32).tobytes())  # far to near, every frame
        self.splats.bind_to_storage_buffer(0)
        self.order.bind_to_storage_buffer(1)
        values = {
            "u_view": tuple(view.T.astype(np.float32).ravel()), "u_focal": camera.focal,
            "u_viewport": (float(camera.width), float(camera.height)), "u_camera_pos": tuple(camera.position),
            "u_stride": self.stride, "u_coeffs": self.coeffs,
        }
        set_uniforms(self.program, **values)
        self.ctx.enable_only(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=self.count)

    def release(self) -> None:
        for obj in (self.vao, self.program, self.splats, self.order):
            obj.release()

#version 430
// Stage 1: per splat, once per frame: optional LBS, view transform, EWA projection, SH colour,
// culling and a depth key (ascending keys: near to far). Visible splats append (key, index) for
// the sort and widen the screen rectangle the splats cover. With a level-of-detail budget only the
// splats ranked below it are prepared, their covariances scaled by u_lod_scale².
// Defines: SH_COEFFS (1/4/9/16), KEY_BITS (16, 24 or 32). Numpy twin: drive_core/render/twin.py.

layout(local_size_x = 128) in;

#include "splat_layout.glsl"
#include "texel_rows.glsl"

// Inputs as texel rows (texel_rows.glsl, read with texelFetch: faster than storage buffers on CPU
// rasterisers): the splats' [mean xyz, opacity | Σ00 Σ01 Σ02 Σ11 | Σ12 Σ22 - -] (rest pose,
// activated opacity), their SH coefficients (SH_COEFFS, 3), with u_use_lbs their skins
// [4 joint indices (as floats), 4 weights] and the skinning matrices (16 floats, column-major).
uniform sampler2D u_splats;
uniform sampler2D u_sh;
uniform sampler2D u_skin;
uniform sampler2D u_bones;
#define SH_TEXELS ((SH_COEFFS * 3 + 3) / 4)
// The renderer copies them into texel rows for the passes after the sort (prepared_rows.glsl).
layout(std430, binding = 2) writeonly buffer Prepared { PreparedSplat prepared[]; };
layout(std430, binding = 3) writeonly buffer Keys { uint keys[]; };
layout(std430, binding = 4) writeonly buffer Values { uint values[]; };
DRAW_COMMAND_BUFFER(5);
SCREEN_BOUNDS_BUFFER(9);
layout(std430, binding = 10) readonly buffer LodRank { uint lod_rank[]; };  // (N,) a permutation

uniform uint u_count;
uniform mat4 u_view;           // world -> view (camera looks down -Z, +Y up)
uniform vec3 u_camera_pos;     // world
uniform vec2 u_focal;          // fx, fy in pixels
uniform vec2 u_principal;      // cx, cy in pixels (y down)
uniform vec2 u_viewport;       // width, height in pixels
uniform vec2 u_tan_half_fov;   // tan(fov_x / 2), tan(fov_y / 2)
uniform float u_near;
uniform vec2 u_key_depth_range;  // depths mapped onto the key range (KEY_BITS < 32)
uniform bool u_use_lbs;
uniform uint u_budget;         // splats with lod_rank < u_budget are drawn (u_count: all)
uniform float u_lod_scale;     // standard deviations times this (1 without a budget)

// A splat's SH coefficients (SH_COEFFS, 3), from its texel row.
void splat_sh(uint splat, out vec3 coeffs[SH_COEFFS]) {
    float f[4 * SH_TEXELS];
    for (uint k = 0u; k < uint(SH_TEXELS); ++k) {
        vec4 texel = row_texel(u_sh, splat, uint(SH_TEXELS), k);
        for (uint c = 0u; c < 4u; ++c) f[4u * k + c] = texel[c];
    }
    for (uint k = 0u; k < uint(SH_COEFFS); ++k) coeffs[k] = vec3(f[3u * k], f[3u * k + 1u], f[3u * k + 2u]);
}

#include "sh.glsl"

mat4 bone(int b) {
    return mat4(row_texel(u_bones, uint(b), 4u, 0u), row_texel(u_bones, uint(b), 4u, 1u),
                row_texel(u_bones, uint(b), 4u, 2u), row_texel(u_bones, uint(b), 4u, 3u));
}

uint depth_key(float depth) {
#if KEY_BITS == 32
    return floatBitsToUint(depth);  // positive floats order like their bits
#else
    float t = clamp((depth - u_key_depth_range.x) / (u_key_depth_range.y - u_key_depth_range.x), 0.0, 1.0);
    const float key_max = float((1u << KEY_BITS) - 1u);
    return uint(t * key_max + 0.5);  // near splats first: ascending keys = front to back
#endif
}

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= u_count) return;
    if (u_budget < u_count && lod_rank[i] >= u_budget) return;
    vec4 mean_opacity = row_texel(u_splats, i, 3u, 0u);
    vec4 cov_a = row_texel(u_splats, i, 3u, 1u), cov_b = row_texel(u_splats, i, 3u, 2u);
    vec3 mean = mean_opacity.xyz;
    float opacity = mean_opacity.w;
    mat3 cov = mat3(cov_a.x, cov_a.y, cov_a.z,
                    cov_a.y, cov_a.w, cov_b.x,
                    cov_a.z, cov_b.x, cov_b.y) * (u_lod_scale * u_lod_scale);
    mat3 a3 = mat3(1.0);
    if (u_use_lbs) {  // the LBS hook: A = Σ w_k M_k; identity when no rig is bound
        ivec4 bi = ivec4(row_texel(u_skin, i, 2u, 0u));
        vec4 bw = row_texel(u_skin, i, 2u, 1u);
        mat4 a = bw.x * bone(bi.x) + bw.y * bone(bi.y) + bw.z * bone(bi.z) + bw.w * bone(bi.w);
        a3 = mat3(a);
        mean = (a * vec4(mean, 1.0)).xyz;
        cov = a3 * cov * transpose(a3);
    }

    vec3 t = (u_view * vec4(mean, 1.0)).xyz;
    float depth = -t.z;
    if (depth < u_near || opacity < 1.0 / 255.0) return;

    // EWA: Jacobian of the pinhole projection, with the usual 1.3x frustum clamp.
    vec2 lim = 1.3 * u_tan_half_fov;
    vec2 txy = clamp(t.xy / depth, -lim, lim) * depth;
    mat3 j = mat3(u_focal.x / depth, 0.0, 0.0,
                  0.0, -u_focal.y / depth, 0.0,
                  u_focal.x * txy.x / (depth * depth), -u_focal.y * txy.y / (depth * depth), 0.0);
    mat3 w = mat3(u_view);
    mat3 tm = j * w;
    mat3 cov2 = tm * cov * transpose(tm);
    float ca = cov2[0][0] + 0.3, cb = cov2[1][0], cc = cov2[1][1] + 0.3;
    float det = ca * cc - cb * cb;
    if (!(det > 0.0)) return;
    float mid = 0.5 * (ca + cc);
    float disc = sqrt(max(mid * mid - det, 0.0));
    float lambda_major = mid + disc, lambda_minor = max(mid - disc, 1e-12);
    float radius = 3.0 * sqrt(lambda_major);

    vec2 center = vec2(u_principal.x + u_focal.x * t.x / depth, u_principal.y - u_focal.y * t.y / depth);
    if (center.x + radius < 0.0 || center.x - radius > u_viewport.x ||
        center.y + radius < 0.0 || center.y - radius > u_viewport.y) return;

    // Quad extent: where alpha falls below 1/255, at most MAX_EXTENT sigma, along each principal axis.
    float k = min(MAX_EXTENT, sqrt(2.0 * log(255.0 * opacity)));
    vec2 axis = abs(cb) > 1e-9 * (ca + cc) ? normalize(vec2(cb, lambda_major - ca))
                                           : (ca >= cc ? vec2(1.0, 0.0) : vec2(0.0, 1.0));

    vec3 dir = normalize(mean - u_camera_pos);
    if (u_use_lbs) dir = normalize(transpose(a3) * dir);  // view direction in the rest frame

    PreparedSplat p;
    p.center_depth_radius = vec4(center, depth, radius);
    p.conic_opacity = vec4(cc / det, -cb / det, ca / det, opacity);
    vec3 coeffs[SH_COEFFS];
    splat_sh(i, coeffs);
    p.color_minor = vec4(sh_color(coeffs, dir), k * sqrt(lambda_minor));
    p.major_axis = vec4(axis * k * sqrt(lambda_major), k, 0.0);
    prepared[i] = p;

    ivec2 lo = ivec2(floor(max(center - radius, vec2(0.0))));
    ivec2 hi = ivec2(ceil(min(center + radius, u_viewport)));
    atomicMin(bounds[0], lo.x);
    atomicMin(bounds[1], lo.y);
    atomicMax(bounds[2], hi.x);
    atomicMax(bounds[3], hi.y);
    atomicAdd(quad_pixels, uint(4.0 * length(p.major_axis.xy) * p.color_minor.w + 0.5));

    uint slot = atomicAdd(instance_count, 1u);
    keys[slot] = depth_key(depth);
    values[slot] = i;
}

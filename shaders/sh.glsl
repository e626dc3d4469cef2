// Real spherical harmonics, degree 0-3, as 3DGS uses them. Numpy twin: drive_core/sh.py.
// Needs SH_COEFFS (1, 4, 9 or 16) defined and a buffer read through sh_coeff(splat, k).

const float SH_C0 = 0.28209479177387814;
const float SH_C1 = 0.4886025119029199;
const float SH_C2[5] = float[5](1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                                -1.0925484305920792, 0.5462742152960396);
const float SH_C3[7] = float[7](-0.5900435899266435, 2.890611442640554, -0.4570457994644658,
                                0.3731763325901154, -0.4570457994644658, 1.445305721320277,
                                -0.5900435899266435);

// Colour 0.5 + sum_k c_k B_k(dir), clamped at 0. dir is a unit vector in the splat's rest frame.
vec3 sh_color(uint splat, vec3 dir) {
    vec3 c = SH_C0 * sh_coeff(splat, 0u);
#if SH_COEFFS > 1
    float x = dir.x, y = dir.y, z = dir.z;
    c += -SH_C1 * y * sh_coeff(splat, 1u) + SH_C1 * z * sh_coeff(splat, 2u) - SH_C1 * x * sh_coeff(splat, 3u);
#endif
#if SH_COEFFS > 4
    float xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
    c += SH_C2[0] * xy * sh_coeff(splat, 4u)
       + SH_C2[1] * yz * sh_coeff(splat, 5u)
       + SH_C2[2] * (2.0 * zz - xx - yy) * sh_coeff(splat, 6u)
       + SH_C2[3] * xz * sh_coeff(splat, 7u)
       + SH_C2[4] * (xx - yy) * sh_coeff(splat, 8u);
#endif
#if SH_COEFFS > 9
    c += SH_C3[0] * y * (3.0 * xx - yy) * sh_coeff(splat, 9u)
       + SH_C3[1] * xy * z * sh_coeff(splat, 10u)
       + SH_C3[2] * y * (4.0 * zz - xx - yy) * sh_coeff(splat, 11u)
       + SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * sh_coeff(splat, 12u)
       + SH_C3[4] * x * (4.0 * zz - xx - yy) * sh_coeff(splat, 13u)
       + SH_C3[5] * z * (xx - yy) * sh_coeff(splat, 14u)
       + SH_C3[6] * x * (xx - 3.0 * yy) * sh_coeff(splat, 15u);
#endif
    return max(c + 0.5, vec3(0.0));
}

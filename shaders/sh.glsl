// Real spherical harmonics, degree 0-3, as 3DGS uses them. Numpy twin: drive_core/sh.py.
// Needs SH_COEFFS (1, 4, 9 or 16) defined.

const float SH_C0 = 0.28209479177387814;
const float SH_C1 = 0.4886025119029199;
const float SH_C2[5] = float[5](1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                                -1.0925484305920792, 0.5462742152960396);
const float SH_C3[7] = float[7](-0.5900435899266435, 2.890611442640554, -0.4570457994644658,
                                0.3731763325901154, -0.4570457994644658, 1.445305721320277,
                                -0.5900435899266435);

// Colour 0.5 + sum_k coeffs_k B_k(dir), clamped at 0. dir is a unit vector in the splat's rest frame.
vec3 sh_color(vec3 coeffs[SH_COEFFS], vec3 dir) {
    vec3 c = SH_C0 * coeffs[0];
#if SH_COEFFS > 1
    float x = dir.x, y = dir.y, z = dir.z;
    c += -SH_C1 * y * coeffs[1] + SH_C1 * z * coeffs[2] - SH_C1 * x * coeffs[3];
#endif
#if SH_COEFFS > 4
    float xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
    c += SH_C2[0] * xy * coeffs[4]
       + SH_C2[1] * yz * coeffs[5]
       + SH_C2[2] * (2.0 * zz - xx - yy) * coeffs[6]
       + SH_C2[3] * xz * coeffs[7]
       + SH_C2[4] * (xx - yy) * coeffs[8];
#endif
#if SH_COEFFS > 9
    c += SH_C3[0] * y * (3.0 * xx - yy) * coeffs[9]
       + SH_C3[1] * xy * z * coeffs[10]
       + SH_C3[2] * y * (4.0 * zz - xx - yy) * coeffs[11]
       + SH_C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * coeffs[12]
       + SH_C3[4] * x * (4.0 * zz - xx - yy) * coeffs[13]
       + SH_C3[5] * z * (xx - yy) * coeffs[14]
       + SH_C3[6] * x * (xx - 3.0 * yy) * coeffs[15];
#endif
    return max(c + 0.5, vec3(0.0));
}

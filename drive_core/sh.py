"""Real spherical harmonics as 3DGS uses them (degree 0-3), evaluated in numpy.

The GLSL twin is `shaders/sh.glsl`. Constants are the reference rasterizer's.
"""

from __future__ import annotations

import numpy as np

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
SH_C3 = (
    -0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
    -0.4570457994644658, 1.445305721320277, -0.5900435899266435,
)

#: Number of SH coefficients per colour channel for each degree.
SH_COUNTS = {0: 1, 1: 4, 2: 9, 3: 16}


def sh_degree_for_count(k: int) -> int:
    """Degree for K coefficients per channel; K must be 1, 4, 9 or 16."""
    for degree, count in SH_COUNTS.items():
        if count == k:
            return degree
    raise ValueError(f"{k} SH coefficients per channel is not a valid count (1, 4, 9 or 16)")


def sh_basis(dirs: np.ndarray, degree: int) -> np.ndarray:
    """dirs: (..., 3) unit vectors -> basis values (..., K) with K = (degree+1)^2."""
    x, y, z = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    out = [np.full_like(x, SH_C0)]
    if degree >= 1:
        out += [-SH_C1 * y, SH_C1 * z, -SH_C1 * x]
    if degree >= 2:
        xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
        out += [
            SH_C2[0] * xy, SH_C2[1] * yz, SH_C2[2] * (2 * zz - xx - yy), SH_C2[3] * xz, SH_C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            SH_C3[0] * y * (3 * xx - yy),
            SH_C3[1] * xy * z,
            SH_C3[2] * y * (4 * zz - xx - yy),
            SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            SH_C3[4] * x * (4 * zz - xx - yy),
            SH_C3[5] * z * (xx - yy),
            SH_C3[6] * x * (xx - 3 * yy),
        ]
    return np.stack(out, axis=-1)


def sh_to_rgb(sh: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """sh: (N, K, 3), dirs: (N, 3) unit view directions -> colour (N, 3), 0.5 + SH.basis, clamped >= 0."""
    degree = sh_degree_for_count(sh.shape[1])
    basis = sh_basis(dirs, degree)
    return np.maximum(np.einsum("nk,nkc->nc", basis, sh) + 0.5, 0.0)


def rgb_to_sh_dc(rgb: np.ndarray) -> np.ndarray:
    """rgb: (..., 3) in [0, 1] -> DC coefficients (..., 3) that reproduce it view-independently."""
    return (np.asarray(rgb, dtype=np.float64) - 0.5) / SH_C0


def _fibonacci_directions(count: int) -> np.ndarray:
    """(count, 3) float64 unit vectors spread evenly over the sphere (golden-angle spiral)."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


#: Directions the SH band matrices are fitted on: more than the 7 a degree-3 band needs.
_FIT_DIRECTIONS = _fibonacci_directions(32)
#: Splats per chunk when rotating SH per splat (bounds the (chunk, directions, K) temporaries).
_ROTATE_CHUNK = 16_384


def sh_rotation_matrices(rotation: np.ndarray, degree: int) -> list[np.ndarray]:
    """Per-band matrices D_l (2l+1, 2l+1) such that rotating a radiance field by `rotation` (3, 3)
    maps coefficients c_l to D_l @ c_l, i.e. f'(d) = f(R^T d).

    Each band is closed under rotation, so D_l is found exactly by least squares over sample
    directions: basis(R^T d) = basis(d) @ D_l."""
    full = sh_basis(_FIT_DIRECTIONS, degree)
    rotated = sh_basis(_FIT_DIRECTIONS @ np.asarray(rotation, dtype=np.float64), degree)  # rows are R^T d_i
    mats = []
    for band in range(1, degree + 1):
        lo, hi = band * band, (band + 1) * (band + 1)
        d_band, *_ = np.linalg.lstsq(full[:, lo:hi], rotated[:, lo:hi], rcond=None)
        mats.append(d_band)
    return mats


def rotate_sh(sh: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """SH coefficients (N, K, 3) float64 of radiance turned by R: one rotation (3, 3) for all splats
    or one per splat (N, 3, 3). The result evaluated at d equals `sh` evaluated at Rᵀ d; the DC term
    is unchanged."""
    sh = np.asarray(sh, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    degree = sh_degree_for_count(sh.shape[1])
    out = sh.copy()
    bands = [(l * l, (l + 1) * (l + 1)) for l in range(1, degree + 1)]
    if rotations.ndim == 2:
        for (lo, hi), d in zip(bands, sh_rotation_matrices(rotations, degree)):
            out[:, lo:hi] = np.einsum("jk,nkc->njc", d, sh[:, lo:hi])
        return out
    basis = sh_basis(_FIT_DIRECTIONS, degree)  # (S, K)
    fits = [np.linalg.pinv(basis[:, lo:hi]) for lo, hi in bands]  # (2l+1, S) each
    for start in range(0, len(sh), _ROTATE_CHUNK):
        part = slice(start, start + _ROTATE_CHUNK)
        # rows Rᵀ d_s of each splat: basis(Rᵀ d) = basis(d) @ D, so D = pinv(basis) @ basis(Rᵀ d)
        turned = sh_basis(np.einsum("sj,njk->nsk", _FIT_DIRECTIONS, rotations[part]), degree)  # (n, S, K)
        for (lo, hi), fit in zip(bands, fits):
            d_band = np.einsum("ks,nsj->nkj", fit, turned[:, :, lo:hi])
            out[part, lo:hi] = np.einsum("nkj,njc->nkc", d_band, sh[part, lo:hi])
    return out

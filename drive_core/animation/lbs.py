"""Linear blend skinning of Gaussians in numpy: the twin of the LBS hook in shaders/prepare.comp.

Per splat the hook blends its four bone matrices, `A = Σ_k w_k M_k` (`blend_matrices`, shared with
drive_core.render.twin), and with A₃ the upper 3×3 of A it moves the splat by

* mean        μ' = A₃ μ + a  (a: A's translation column; the bottom row is not used),
* covariance  Σ' = A₃ Σ A₃ᵀ  (exact for the affine map A),
* colour      the rest-pose SH evaluated at the view direction taken back into the rest frame:
  GLSL uses `normalize(A₃ᵀ · dir)`.

`skin_gaussians` produces a posed `Gaussians` that is projected *without* skinning, so the last
step has to be baked into the SH coefficients. It writes A₃ = R P (polar decomposition: R a proper
rotation, P symmetric positive) and rotates each splat's SH by R, so that evaluating the posed SH
at `dir` equals evaluating the rest SH at `Rᵀ · dir` (= R⁻¹ · dir). When A₃ is a rotation, or a
rotation times a uniform scale (one bone, or blended bones that share their rotation), R = A₃/s and
`Rᵀ dir = normalize(A₃ᵀ dir)`: the CPU path and the GPU hook give the same colour. Where bones with
different rotations are blended, A₃ also stretches (P ≠ s·I) and the hook's `normalize(A₃ᵀ dir)`
= `normalize(P Rᵀ dir)` leans toward P's long axes; the exported SH keep only the rotation. Means
and covariances are identical in both paths; degree-0 SH (view-independent colour) is too.

The posed covariance is stored back as scales and a rotation: its eigen-decomposition
A₃ Σ A₃ᵀ = U diag(σ²) Uᵀ, computed as the SVD of its factor A₃ R_g diag(s) (R_g, s: the splat's
rotation and scales), which gives the same U and σ but resolves thin splats to the precision of σ
rather than σ². U is made a proper rotation (det +1) by flipping one column, which leaves the
covariance unchanged, and stored as a quaternion.
"""

from __future__ import annotations

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.pose import blend_matrices
from drive_core.rotation import matrix_to_quat, polar_rotations, quat_to_matrix
from drive_core.sh import rotate_sh

__all__ = ["blend_matrices", "polar_rotations", "rotate_sh", "skin_gaussians", "skin_points"]

#: Smallest scale kept when a posed covariance is degenerate (a singular blend), metres.
MIN_SCALE = 1e-12
def _check_skin(bones: np.ndarray, joint_index: np.ndarray, joint_weight: np.ndarray, count: int):
    """Validated float64 bones (B, 4, 4), int64 joint_index (N, 4), float64 joint_weight (N, 4)."""
    bones = np.asarray(bones, dtype=np.float64)
    if bones.ndim != 3 or bones.shape[1:] != (4, 4) or len(bones) == 0:
        raise DriveValueError(f"bones must be (B>=1, 4, 4), got {bones.shape}")
    if not np.all(np.isfinite(bones)):
        raise DriveValueError("bones must be finite")
    index = np.asarray(joint_index)
    weight = np.asarray(joint_weight, dtype=np.float64)
    if index.shape != (count, 4) or weight.shape != (count, 4):
        raise DriveValueError(
            f"joint_index and joint_weight must be ({count}, 4), got {index.shape} and {weight.shape}")
    if count and not np.issubdtype(index.dtype, np.integer):
        raise DriveValueError("joint_index must be integers")
    if count and (index.min() < 0 or index.max() >= len(bones)):
        raise DriveValueError(f"joint_index must be in 0..{len(bones) - 1}, got {index.min()}..{index.max()}")
    if not np.all(np.isfinite(weight)):
        raise DriveValueError("joint_weight must be finite")
    return bones, index.astype(np.int64), weight


def skin_points(points: np.ndarray, bones: np.ndarray, joint_index: np.ndarray,
                joint_weight: np.ndarray) -> np.ndarray:
    """Posed points (N, 3) float32: A₃ p + a per point, A = Σ_k w_k M_k. points: (N, 3);
    bones: (B, 4, 4) skinning matrices (rest -> posed, column vectors); joint_index: (N, 4) int;
    joint_weight: (N, 4) (rows should sum to 1 for A to be an affine blend)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise DriveValueError(f"points must be (N, 3), got {points.shape}")
    a = blend_matrices(*_check_skin(bones, joint_index, joint_weight, len(points)))
    return (np.einsum("nij,nj->ni", a[:, :3, :3], points) + a[:, :3, 3]).astype(np.float32)


def skin_gaussians(g: Gaussians, bones: np.ndarray, joint_index: np.ndarray, joint_weight: np.ndarray) -> Gaussians:
    """The posed Gaussians (see the module docstring): means A₃ μ + a, covariances A₃ Σ A₃ᵀ stored as
    scales and proper rotations, SH rotated by the polar rotation of A₃, file normals (extras
    nx, ny, nz) rotated by it too; opacities and other extras are copied. bones: (B, 4, 4) skinning
    matrices; joint_index: (N, 4) int; joint_weight: (N, 4)."""
    a = blend_matrices(*_check_skin(bones, joint_index, joint_weight, len(g)))
    a3 = a[:, :3, :3]
    means = np.einsum("nij,nj->ni", a3, g.means.astype(np.float64)) + a[:, :3, 3]
    factor = a3 @ quat_to_matrix(g.quats.astype(np.float64)) * g.scales.astype(np.float64)[:, None, :]
    u, sigma, _ = np.linalg.svd(factor)
    u[np.linalg.det(u) < 0, :, 2] *= -1.0
    rot = polar_rotations(a3)
    extras = dict(g.extras)
    if all(k in extras for k in ("nx", "ny", "nz")):
        normals = np.einsum("nij,nj->ni", rot, np.stack([extras["nx"], extras["ny"], extras["nz"]], axis=1))
        extras.update(nx=normals[:, 0], ny=normals[:, 1], nz=normals[:, 2])
    return Gaussians(
        means=means, log_scales=np.log(np.maximum(sigma, MIN_SCALE)), quats=matrix_to_quat(u),
        opacity_logits=g.opacity_logits, sh=rotate_sh(g.sh, rot), extras=extras,
    )

"""The `Gaussians` type every module shares: stored parameters, activations, transforms."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.rotation import matrix_to_quat, polar_rotations, quat_to_matrix
from drive_core.sh import SH_C0, rotate_sh, sh_degree_for_count


def _f32(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32)


@dataclass(frozen=True)
class Gaussians:
    """A set of N 3D Gaussians in their stored (pre-activation) parameterisation.

    means: (N, 3) float32 centres.
    log_scales: (N, 3) float32 per-axis log standard deviations.
    quats: (N, 4) float32 rotations, (w, x, y, z), not necessarily unit length.
    opacity_logits: (N,) float32, opacity = sigmoid(logit).
    sh: (N, K, 3) float32 SH coefficients, K in {1, 4, 9, 16}; sh[:, 0] is the DC term.
    extras: name -> (N,) float32, per-splat properties a file carried that we don't interpret
        (normals, custom fields); they follow subsetting and concatenation and are written back.
    """

    means: np.ndarray
    log_scales: np.ndarray
    quats: np.ndarray
    opacity_logits: np.ndarray
    sh: np.ndarray
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
            object.__setattr__(self, name, _f32(getattr(self, name)))
        object.__setattr__(self, "extras", {k: _f32(v) for k, v in dict(self.extras).items()})
        n = self.means.shape[0] if self.means.ndim == 2 else -1
        expected = {
            "means": (n, 3), "log_scales": (n, 3), "quats": (n, 4), "opacity_logits": (n,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape or n < 0:
                raise DriveValueError(f"Gaussians.{name} has shape {getattr(self, name).shape}, expected {shape}")
        if self.sh.ndim != 3 or self.sh.shape[0] != n or self.sh.shape[2] != 3:
            raise DriveValueError(f"Gaussians.sh has shape {self.sh.shape}, expected ({n}, K, 3)")
        try:
            sh_degree_for_count(self.sh.shape[1])
        except ValueError as exc:
            raise DriveValueError(f"Gaussians.sh: {exc}") from None
        for key, value in self.extras.items():
            if value.shape != (n,):
                raise DriveValueError(f"Gaussians.extras[{key!r}] has shape {value.shape}, expected ({n},)")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_activated(
        cls,
        means: np.ndarray,
        scales: np.ndarray,
        rotations: np.ndarray,
        opacities: np.ndarray,
        colors: np.ndarray | None = None,
        sh: np.ndarray | None = None,
    ) -> "Gaussians":
        """Build from activated values: scales (N, 3) > 0, rotations (N, 4) wxyz,
        opacities (N,) in (0, 1), and either colours (N, 3) in [0, 1] or sh (N, K, 3)."""
        opac = np.clip(np.asarray(opacities, dtype=np.float64), 1e-6, 1 - 1e-6)
        if sh is None:
            if colors is None:
                raise DriveValueError("Gaussians.from_activated needs colors or sh")
            sh = ((np.asarray(colors, dtype=np.float64) - 0.5) / SH_C0)[:, None, :]
        return cls(
            means=means,
            log_scales=np.log(np.maximum(np.asarray(scales, dtype=np.float64), 1e-12)),
            quats=rotations,
            opacity_logits=np.log(opac / (1 - opac)),
            sh=sh,
        )

    # ----------------------------------------------------------------- basic properties
    def __len__(self) -> int:
        return int(self.means.shape[0])

    @property
    def sh_degree(self) -> int:
        return sh_degree_for_count(self.sh.shape[1])

    @property
    def scales(self) -> np.ndarray:
        """(N, 3) standard deviations, exp(log_scales)."""
        return np.exp(self.log_scales)

    @property
    def opacities(self) -> np.ndarray:
        """(N,) opacity in (0, 1), sigmoid(opacity_logits)."""
        return (1.0 / (1.0 + np.exp(-self.opacity_logits.astype(np.float64)))).astype(np.float32)

    @property
    def unit_quats(self) -> np.ndarray:
        """(N, 4) normalised quaternions (w, x, y, z)."""
        q = self.quats.astype(np.float64)
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        return np.where(norm > 1e-12, q / np.maximum(norm, 1e-12), [1.0, 0, 0, 0]).astype(np.float32)

    @property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) rotation matrices of the Gaussians' principal axes."""
        return quat_to_matrix(self.quats).astype(np.float32)

    @property
    def base_colors(self) -> np.ndarray:
        """(N, 3) view-independent colour 0.5 + C0 * DC, clamped to [0, 1]."""
        return np.clip(0.5 + SH_C0 * self.sh[:, 0, :], 0.0, 1.0)

    def covariances(self) -> np.ndarray:
        """(N, 3, 3) float64 world covariances R S S^T R^T."""
        r = quat_to_matrix(self.quats)
        s2 = np.exp(2.0 * self.log_scales.astype(np.float64))
        return np.einsum("nij,nj,nkj->nik", r, s2, r)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) of the means."""
        if len(self) == 0:
            raise DriveValueError("bounds of an empty Gaussian set")
        return self.means.min(axis=0), self.means.max(axis=0)

    def robust_bounds(self, min_opacity: float = 0.05, trim: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) of the means of splats at least `min_opacity` opaque, ignoring the
        `trim` fraction at each end of each axis (floaters)."""
        if len(self) == 0:
            raise DriveValueError("bounds of an empty Gaussian set")
        pts = self._opaque_means(min_opacity)
        return np.quantile(pts, trim, axis=0), np.quantile(pts, 1.0 - trim, axis=0)

    # ----------------------------------------------------------------- set operations
    def subset(self, index: np.ndarray | slice) -> "Gaussians":
        """The Gaussians selected by a boolean mask (N,), an index array or a slice."""
        return Gaussians(
            means=self.means[index],
            log_scales=self.log_scales[index],
            quats=self.quats[index],
            opacity_logits=self.opacity_logits[index],
            sh=self.sh[index],
            extras={k: v[index] for k, v in self.extras.items()},
        )

    @staticmethod
    def concat(parts: Sequence["Gaussians"]) -> "Gaussians":
        """Concatenate sets. SH is padded with zeros to the highest degree; an extra property is
        kept only when every part has it."""
        if not parts:
            raise DriveValueError("Gaussians.concat needs at least one set")
        k = max(p.sh.shape[1] for p in parts)
        shs = [np.pad(p.sh, ((0, 0), (0, k - p.sh.shape[1]), (0, 0))) for p in parts]
        common = set(parts[0].extras)
        for p in parts[1:]:
            common &= set(p.extras)
        names = [name for name in parts[0].extras if name in common]
        return Gaussians(
            means=np.concatenate([p.means for p in parts]),
            log_scales=np.concatenate([p.log_scales for p in parts]),
            quats=np.concatenate([p.quats for p in parts]),
            opacity_logits=np.concatenate([p.opacity_logits for p in parts]),
            sh=np.concatenate(shs),
            extras={name: np.concatenate([p.extras[name] for p in parts]) for name in names},
        )

    def replace(self, **changes) -> "Gaussians":
        fields = dict(
            means=self.means, log_scales=self.log_scales, quats=self.quats,
            opacity_logits=self.opacity_logits, sh=self.sh, extras=self.extras,
        )
        fields.update(changes)
        return Gaussians(**fields)

    # ----------------------------------------------------------------- transforms
    def transformed(self, matrix: np.ndarray) -> "Gaussians":
        """Apply an affine map `matrix` (4, 4) (column vectors): means M p, covariances
        A Σ A^T with A the upper 3x3 (exact for any affine map), and SH rotated by the
        rotation part of A (its polar factor), so view-dependent colour turns with the splat.

        Extras named nx/ny/nz (file normals) are rotated too; other extras are copied.
        """
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise DriveValueError(f"transform must be a finite (4, 4) matrix, got shape {m.shape}")
        a = m[:3, :3]
        if abs(np.linalg.det(a)) < 1e-20:
            raise DriveValueError("transform is singular")
        means = self.means.astype(np.float64) @ a.T + m[:3, 3]
        rot = polar_rotations(a)  # proper rotation part (a reflection keeps det +1) for quats and SH
        if np.allclose(a, rot * np.cbrt(abs(np.linalg.det(a))), atol=1e-9 * max(1.0, np.abs(a).max())):
            # similarity: rotate the axes and scale them, no eigen-decomposition needed
            s = np.cbrt(abs(np.linalg.det(a)))
            r_new = rot @ quat_to_matrix(self.quats)
            log_scales = self.log_scales.astype(np.float64) + np.log(s)
        else:
            cov = np.einsum("ij,njk,lk->nil", a, self.covariances(), a)
            evals, evecs = np.linalg.eigh(cov)
            flip = np.linalg.det(evecs) < 0
            evecs[flip, :, 0] *= -1
            r_new = evecs
            log_scales = 0.5 * np.log(np.maximum(evals, 1e-30))
        sh = rotate_sh(self.sh, rot)
        extras = dict(self.extras)
        if all(k in extras for k in ("nx", "ny", "nz")):
            normals = np.stack([extras["nx"], extras["ny"], extras["nz"]], axis=1) @ rot.T
            extras.update(nx=normals[:, 0], ny=normals[:, 1], nz=normals[:, 2])
        return Gaussians(
            means=means, log_scales=log_scales, quats=matrix_to_quat(r_new),
            opacity_logits=self.opacity_logits, sh=sh, extras=extras,
        )

    # ----------------------------------------------------------------- canonical frame
    def canonical_frame(self, min_opacity: float = 0.05, trim: float = 0.002,
                        centre: str = "bounds") -> "CanonicalFrame":
        """The similarity that puts the character in the canonical frame: feet at y=0,
        height 1, centred in x and z. Low-opacity splats and the `trim` fraction of outliers
        at each end of each axis (floaters) are ignored when measuring the bounds. centre:
        "bounds" centres the bounds (the convention every model was trained in); "median" the
        median (x, z) of those splats, which stays on the body when a long prop (a staff held
        forward) stretches the bounds past it."""
        if centre not in ("bounds", "median"):
            raise DriveValueError(f"unknown centre {centre!r}: use bounds or median")
        lo, hi = self.robust_bounds(min_opacity, trim)
        height = float(hi[1] - lo[1])
        if not np.isfinite(height) or height <= 1e-9:
            raise DriveValueError("cannot frame a set with zero height")
        if centre == "bounds":
            middle = (lo + hi) / 2
        else:
            middle = np.median(self._opaque_means(min_opacity).astype(np.float64), axis=0)
        return CanonicalFrame(scale=1.0 / height, offset=np.array([-middle[0], -lo[1], -middle[2]]))

    def centre_shift(self, min_opacity: float = 0.05, trim: float = 0.002) -> float:
        """Distance in x-z between the "bounds" and the "median" centres of `canonical_frame`, as
        a fraction of the height."""
        bounds = self.canonical_frame(min_opacity, trim)
        median = self.canonical_frame(min_opacity, trim, centre="median")
        return float(np.hypot(*(bounds.offset - median.offset)[[0, 2]]) * bounds.scale)

    def _opaque_means(self, min_opacity: float) -> np.ndarray:
        """(M, 3) means of the splats at least `min_opacity` opaque (all when fewer than 4)."""
        pts = self.means[self.opacities >= min_opacity]
        return pts if len(pts) >= 4 else self.means


@dataclass(frozen=True)
class CanonicalFrame:
    """p_canonical = scale * (p + offset). offset: (3,) in file units."""

    scale: float
    offset: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) file -> canonical."""
        m = np.eye(4)
        m[:3, :3] *= self.scale
        m[:3, 3] = self.scale * np.asarray(self.offset, dtype=np.float64)
        return m

    @property
    def inverse_matrix(self) -> np.ndarray:
        """(4, 4) canonical -> file."""
        m = np.eye(4)
        m[:3, :3] /= self.scale
        m[:3, 3] = -np.asarray(self.offset, dtype=np.float64)
        return m

    def to_canonical(self, points: np.ndarray) -> np.ndarray:
        """points: (..., 3) file coordinates -> (..., 3) canonical."""
        return (self.scale * (np.asarray(points, dtype=np.float64) + self.offset)).astype(np.float32)

    def to_file(self, points: np.ndarray) -> np.ndarray:
        """points: (..., 3) canonical -> (..., 3) file coordinates."""
        return (np.asarray(points, dtype=np.float64) / self.scale - self.offset).astype(np.float32)

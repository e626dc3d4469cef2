"""Make clean mesh-sampled discs look like Gaussians from a generator (LGM-style): position
jitter, thicker and noisier shapes, opacity noise, colour noise and baked shading, missing
patches, and low-opacity floaters around the character."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.sh import rgb_to_sh_dc

#: At most this fraction of the surface splats falls into missing patches.
MAX_PATCH_FRACTION = 0.08
_LIGHT = np.array([0.3, 0.8, 0.5]) / np.linalg.norm([0.3, 0.8, 0.5])


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges (lo, hi) from which each character draws its own amount of every effect.

    jitter: std (metres) of the position noise. thickness: the disc's normal-axis scale as a
    fraction of its in-plane scale. scale_noise / opacity_noise: std of the noise added to log
    scales / opacity logits. color_noise: std of the RGB noise. shading: strength of the baked
    lighting (0 flat). floaters: fraction of all splats that are floaters; floater_spread: std
    (metres) of their distance from the surface. patches: how many holes (integers); patch_radius:
    their radius in metres.
    """

    jitter: tuple[float, float] = (0.0, 0.004)
    thickness: tuple[float, float] = (0.02, 0.5)
    scale_noise: tuple[float, float] = (0.05, 0.3)
    opacity_noise: tuple[float, float] = (0.1, 1.0)
    color_noise: tuple[float, float] = (0.0, 0.04)
    shading: tuple[float, float] = (0.0, 0.3)
    floaters: tuple[float, float] = (0.0, 0.02)
    floater_spread: tuple[float, float] = (0.01, 0.05)
    patches: tuple[int, int] = (0, 4)
    patch_radius: tuple[float, float] = (0.02, 0.06)

    @staticmethod
    def none() -> "AugmentConfig":
        """No augmentation: the clean discs, no floaters, no holes."""
        zero = (0.0, 0.0)
        return AugmentConfig(jitter=zero, thickness=(0.01, 0.01), scale_noise=zero, opacity_noise=zero,
                             color_noise=zero, shading=zero, floaters=zero, floater_spread=zero, patches=(0, 0),
                             patch_radius=zero)


def surface_budget(n_splats: int, floater_fraction: float) -> tuple[int, int]:
    """(surface splats to keep, floaters) for `n_splats` in all."""
    floaters = int(round(n_splats * floater_fraction))
    return n_splats - floaters, floaters


def oversample(n_surface: int) -> int:
    """How many surface splats to sample so that `n_surface` remain after the holes."""
    return int(np.ceil(n_surface / (1.0 - MAX_PATCH_FRACTION)))


def keep_after_patches(means: np.ndarray, n_keep: int, count: int, radius: float,
                       rng: np.random.Generator) -> np.ndarray:
    """(n_keep,) sorted indices into means (M, 3) that survive `count` spherical holes of
    `radius` centred on random splats (holes are shrunk at random if they would take too many)."""
    removed = np.zeros(len(means), dtype=bool)
    for centre in rng.integers(0, len(means), count):
        removed |= np.sum((means - means[centre]) ** 2, axis=1) < radius ** 2
    kept = np.flatnonzero(~removed)
    if len(kept) < n_keep:
        back = rng.choice(np.flatnonzero(removed), n_keep - len(kept), replace=False)
        kept = np.sort(np.concatenate([kept, back]))
    return np.sort(rng.choice(kept, n_keep, replace=False))


def draw(rng: np.random.Generator, span: tuple[float, float]) -> float:
    lo, hi = span
    return float(rng.uniform(lo, hi)) if hi > lo else float(lo)


def roughen(g: Gaussians, rng: np.random.Generator, config: AugmentConfig) -> Gaussians:
    """The surface discs with jitter, thickness, scale/opacity/colour noise and shading."""
    n = len(g)
    rot = g.rotations.astype(np.float64)
    normal = rot[:, :, 2]
    means = g.means + rng.normal(0.0, draw(rng, config.jitter), (n, 3))
    log_scales = g.log_scales.astype(np.float64).copy()
    log_scales[:, 2] = log_scales[:, 0] + np.log(max(draw(rng, config.thickness), 1e-4))
    log_scales += rng.normal(0.0, draw(rng, config.scale_noise), (n, 3))
    logits = g.opacity_logits + rng.normal(0.0, draw(rng, config.opacity_noise), n)
    shade = draw(rng, config.shading)
    rgb = g.base_colors.astype(np.float64) * ((1 - shade) + shade * np.abs(normal @ _LIGHT))[:, None]
    rgb += rng.normal(0.0, draw(rng, config.color_noise), (n, 3))
    return Gaussians(means=means, log_scales=log_scales, quats=g.quats, opacity_logits=logits,
                     sh=rgb_to_sh_dc(np.clip(rgb, 0.0, 1.0))[:, None, :])


def floaters(surface: Gaussians, count: int, spread: float, rng: np.random.Generator) -> Gaussians:
    """`count` faint, blurry splats scattered `spread` (std, metres) around random surface splats."""
    pick = rng.integers(0, len(surface), count)
    means = surface.means[pick] + rng.normal(0.0, spread, (count, 3))
    q = rng.normal(size=(count, 4))
    rgb = np.clip(surface.base_colors[pick] + rng.normal(0.0, 0.15, (count, 3)), 0.0, 1.0)
    return Gaussians.from_activated(means, np.exp(rng.uniform(np.log(0.004), np.log(0.03), (count, 3))),
                                    q / np.linalg.norm(q, axis=1, keepdims=True), rng.uniform(0.02, 0.2, count),
                                    colors=rgb)


def nearest_joint(points: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(P,) index of the nearest of joints (J, 3) to each of points (P, 3)."""
    d = np.sum((points[:, None, :] - joints[None, :, :]) ** 2, axis=2)
    return np.argmin(d, axis=1)


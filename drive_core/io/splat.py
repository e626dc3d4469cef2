"""antimatter15 `.splat` files: 32 bytes a splat, no header.

Per splat: position 3 x f32, scale 3 x f32 (activated, not log), RGBA 4 x u8 (alpha =
sigmoid(opacity) * 255), rotation 4 x u8 = (q / |q|) * 128 + 128, w first. All little-endian.
The format holds SH degree 0 only; writing drops higher SH bands and extras, and keeps the
splat order (no sorting by size, unlike the original converter).
"""

from __future__ import annotations

import os

import numpy as np

from drive_core.errors import DriveFormatError
from drive_core.gaussians import Gaussians
from drive_core.atomic import write_atomic
from drive_core.io.ply import check_writable, read_file_bytes
from drive_core.sh import SH_C0

SPLAT_DTYPE = np.dtype([("position", "<f4", (3,)), ("scale", "<f4", (3,)),
                        ("rgba", "u1", (4,)), ("rotation", "u1", (4,))])
_MIN_SCALE = 1e-30  # a scale of exactly 0 (an underflowed exp) becomes this


def byte_opacity_logits(alpha: np.ndarray) -> np.ndarray:
    """alpha: (N,) bytes 0-255 -> (N,) float32 logits; 0 and 255 are clamped half a step in
    so the logits stay finite (about -6.2 and +6.2)."""
    a = np.clip(np.asarray(alpha, dtype=np.float64) / 255.0, 0.5 / 255.0, 254.5 / 255.0)
    return np.log(a / (1.0 - a)).astype(np.float32)


def read_splat(path: str | os.PathLike) -> Gaussians:
    """Read a `.splat` file: SH degree 0 from the RGB, opacity from alpha, log scales."""
    data = read_file_bytes(path)
    if len(data) == 0:
        raise DriveFormatError(path, "no splats: the file is empty")
    if len(data) % SPLAT_DTYPE.itemsize:
        raise DriveFormatError(path, f"size {len(data)} bytes is not a multiple of 32 (truncated or not a .splat file)")
    rows = np.frombuffer(data, SPLAT_DTYPE)
    with np.errstate(invalid="ignore"):  # signalling NaNs warn when cast; they are rejected next
        pos = rows["position"].astype(np.float32)
        scale = rows["scale"].astype(np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(scale))):
        raise DriveFormatError(path, "NaN or infinite positions or scales")
    if np.any(scale < 0):
        raise DriveFormatError(path, f"{int(np.sum(np.any(scale < 0, axis=1)))} splats have negative scales")
    rgb = rows["rgba"][:, :3].astype(np.float64) / 255.0
    return Gaussians(
        means=pos,
        log_scales=np.log(np.maximum(scale, _MIN_SCALE)),
        quats=(rows["rotation"].astype(np.float32) - 128.0) / 128.0,
        opacity_logits=byte_opacity_logits(rows["rgba"][:, 3]),
        sh=((rgb - 0.5) / SH_C0)[:, None, :],
    )


def write_splat(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` as a `.splat` file, atomically (SH degree 0 colour only)."""
    check_writable(g)
    rows = np.zeros(len(g), dtype=SPLAT_DTYPE)
    rows["position"] = g.means
    rows["scale"] = np.minimum(np.exp(g.log_scales.astype(np.float64)), np.finfo(np.float32).max)
    rgb = np.clip(0.5 + SH_C0 * g.sh[:, 0, :].astype(np.float64), 0.0, 1.0)
    rows["rgba"][:, :3] = np.round(rgb * 255.0)
    rows["rgba"][:, 3] = np.round(g.opacities.astype(np.float64) * 255.0)
    rows["rotation"] = np.clip(np.round(g.unit_quats.astype(np.float64) * 128.0 + 128.0), 0, 255)
    write_atomic(path, [rows.tobytes()])

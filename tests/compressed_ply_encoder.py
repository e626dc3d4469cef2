"""A PlayCanvas compressed PLY encoder, for tests only (the library only reads the format).

Written from the layout described in drive_core/io/compressed_ply.py so the reader can be
tested on round-trip data within quantisation tolerance.
"""

from __future__ import annotations

import numpy as np

from drive_core.gaussians import Gaussians
from drive_core.sh import SH_C0

CHUNK = 256


def _unorm(t: np.ndarray, bits: int) -> np.ndarray:
    top = (1 << bits) - 1
    return np.clip(np.floor(t * top + 0.5), 0, top).astype(np.uint64)


def _normalise(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = hi - lo
    return np.where(span > 1e-5, (x - lo) / np.where(span > 1e-5, span, 1.0), 0.0)


def _pack111011(t: np.ndarray) -> np.ndarray:
    return (_unorm(t[:, 0], 11) << 21) | (_unorm(t[:, 1], 10) << 11) | _unorm(t[:, 2], 11)


def _pack_rotation(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    which = np.argmax(np.abs(q), axis=1)
    q = np.where(q[np.arange(len(q)), which][:, None] < 0, -q, q)
    word = which.astype(np.uint64)
    for slot in range(4):
        pass_through = which != slot
        value = _unorm(q[:, slot] / np.sqrt(2.0) + 0.5, 10)
        word = np.where(pass_through, (word << 10) | value, word)
    return word


def encode_compressed_ply(g: Gaussians, chunk_colors: bool = True, byte_order: str = "<") -> bytes:
    """Bytes of a compressed PLY holding `g` (SH rest bands go to an `sh` element)."""
    n = len(g)
    n_chunks = -(-n // CHUNK)
    idx = np.arange(n) // CHUNK
    means = g.means.astype(np.float64)
    scales = np.clip(g.log_scales.astype(np.float64), -20, 20)
    rgb = g.sh[:, 0, :].astype(np.float64) * SH_C0 + 0.5
    table, pos, sc, col = [], np.zeros((n, 3)), np.zeros((n, 3)), rgb.copy()
    for c in range(n_chunks):
        sel = idx == c
        row = []
        for values, out in ((means, pos), (scales, sc)):
            lo, hi = values[sel].min(0), values[sel].max(0)
            out[sel] = _normalise(values[sel], lo, hi)
            row += [lo, hi]
        if chunk_colors:
            lo, hi = rgb[sel].min(0), rgb[sel].max(0)
            col[sel] = _normalise(rgb[sel], lo, hi)
            row += [lo, hi]
        table.append(np.concatenate(row))
    alpha = _unorm(g.opacities.astype(np.float64), 8)
    color_word = (_unorm(col[:, 0], 8) << 24) | (_unorm(col[:, 1], 8) << 16) | (_unorm(col[:, 2], 8) << 8) | alpha
    words = np.stack([_pack111011(pos), _pack_rotation(g.quats.astype(np.float64)),
                      _pack111011(sc), color_word], axis=1).astype(np.uint32)

    chunk_props = ["min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
                   "min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z"]
    if chunk_colors:
        chunk_props += ["min_r", "min_g", "min_b", "max_r", "max_g", "max_b"]
    fmt = "binary_little_endian" if byte_order == "<" else "binary_big_endian"
    head = ["ply", f"format {fmt} 1.0", "comment test encoder", f"element chunk {n_chunks}"]
    head += [f"property float {p}" for p in chunk_props]
    head += [f"element vertex {n}"] + [f"property uint {p}" for p in
                                      ("packed_position", "packed_rotation", "packed_scale", "packed_color")]
    k = g.sh.shape[1]
    body = [np.asarray(table).astype(byte_order + "f4").tobytes(), words.astype(byte_order + "u4").tobytes()]
    if k > 1:
        rest = g.sh[:, 1:, :].astype(np.float64).transpose(0, 2, 1).reshape(n, 3 * (k - 1))  # channel-major
        head += [f"element sh {n}"] + [f"property uchar f_rest_{i}" for i in range(3 * (k - 1))]
        body.append(np.clip(np.trunc((rest / 8.0 + 0.5) * 256.0), 0, 255).astype(np.uint8).tobytes())
    head += ["end_header", ""]
    return "\n".join(head).encode("ascii") + b"".join(body)

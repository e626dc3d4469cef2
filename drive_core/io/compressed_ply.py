"""PlayCanvas / SuperSplat compressed PLY, read and written.

Layout, as PlayCanvas' engine and splat-transform read and write it:
* element `chunk`, one row per 256 splats (the last one may be partial), float properties
  `min_x min_y min_z max_x max_y max_z min_scale_x.._z max_scale_x.._z` and, in newer files,
  `min_r min_g min_b max_r max_g max_b`. Scales are log scales; colours are 0.5 + C0 * f_dc.
* element `vertex`, uint properties `packed_position packed_rotation packed_scale packed_color`:
  - position and scale: 11/10/11 bits (x in bits 21-31, y 11-20, z 0-10), unorm, lerped
    between the chunk's min and max;
  - rotation: bits 30-31 hold which of (rot_0, rot_1, rot_2, rot_3) = (w, x, y, z) is largest
    in magnitude (made positive), then the other three in order, 10 bits each from bit 20
    down, unorm mapped to [-1/sqrt2, 1/sqrt2]; the largest is sqrt(1 - sum of squares);
  - colour: 8 bits each of r (bits 24-31), g, b, alpha; rgb unorm lerped in the chunk's
    colour range when it has one (else taken as is); alpha is the opacity.
* optional element `sh`: uchar `f_rest_0..M-1` (M = 9, 24, 45, channel-major as in INRIA PLY),
  quantised by the writer as trunc((v / 8 + 0.5) * 256) clamped to 0..255. We decode the
  bucket centre, (q + 0.5) / 256 * 8 - 4, with 0 and 255 mapped to -4 and +4 (as
  splat-transform does; PlayCanvas' engine uses q * 8 / 255 - 4, at most 1/64 away).
"""

from __future__ import annotations

import os

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveFormatError
from drive_core.gaussians import Gaussians
from drive_core.io.ply import PlyHeader, read_file_bytes, read_ply_elements, read_ply_header
from drive_core.io.splat import byte_opacity_logits
from drive_core.sh import SH_C0

CHUNK_SIZE = 256
CHUNK_BOUNDS = ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
                "min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z")
CHUNK_COLORS = ("min_r", "min_g", "min_b", "max_r", "max_g", "max_b")
PACKED = ("packed_position", "packed_rotation", "packed_scale", "packed_color")
_SH_COUNTS = {9: 4, 24: 9, 45: 16}  # f_rest properties -> SH coefficients per channel


def is_compressed_ply(header: PlyHeader) -> bool:
    """True when the header has a `chunk` element and a vertex with `packed_position`."""
    vertex = header.element("vertex")
    return header.element("chunk") is not None and vertex is not None and "packed_position" in vertex.names


def read_compressed_ply(path: str | os.PathLike) -> Gaussians:
    data = read_file_bytes(path)
    return decode_compressed_ply(data, read_ply_header(data, path), path)


def _require(header: PlyHeader, name: str, props: tuple[str, ...], path):
    el = header.element(name)
    if el is None:
        raise DriveFormatError(path, f"compressed PLY has no {name!r} element")
    missing = [p for p in props if p not in el.names]
    if missing:
        raise DriveFormatError(path, f"compressed PLY element {name!r} lacks properties: {', '.join(missing)}")
    if el.has_lists:
        raise DriveFormatError(path, f"compressed PLY element {name!r} has list properties")
    return el


def _words(rows: np.ndarray, name: str, path) -> np.ndarray:
    """(N,) uint32 bit patterns of a 32-bit integer column (binary, or integral ASCII values)."""
    col = rows[name]
    if col.dtype.kind == "f":
        if not (np.all(np.isfinite(col)) and np.all(col == np.floor(col))
                and np.all(col >= -2.0**31) and np.all(col < 2.0**32)):
            raise DriveFormatError(path, f"{name}: values are not 32-bit integers")
    return (col.astype(np.int64) & 0xFFFFFFFF).astype(np.uint32)


def _unorm(words: np.ndarray, shift: int, bits: int) -> np.ndarray:
    return ((words >> np.uint32(shift)) & np.uint32((1 << bits) - 1)).astype(np.float64) / ((1 << bits) - 1)


def _lerp(lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> np.ndarray:
    return lo * (1.0 - t) + hi * t


def _unpack_rotation(words: np.ndarray) -> np.ndarray:
    """(N,) packed words -> (N, 4) quaternions (rot_0..rot_3 = w, x, y, z)."""
    abc = np.stack([(_unorm(words, s, 10) - 0.5) * np.sqrt(2.0) for s in (20, 10, 0)], axis=1)
    largest = np.sqrt(np.maximum(0.0, 1.0 - np.sum(abc * abc, axis=1)))
    which = (words >> np.uint32(30)).astype(np.int64)
    q = np.empty((len(words), 4))
    for slot in range(4):
        rows = np.nonzero(which == slot)[0]
        q[rows, slot] = largest[rows]
        q[rows[:, None], [i for i in range(4) if i != slot]] = abc[rows]
    return q


def decode_compressed_ply(data: bytes, header: PlyHeader, path) -> Gaussians:
    """Gaussians from compressed PLY `data` whose parsed header is `header`."""
    chunk_el = _require(header, "chunk", CHUNK_BOUNDS, path)
    vertex_el = _require(header, "vertex", PACKED, path)
    has_colors = any(p in chunk_el.names for p in CHUNK_COLORS)
    if has_colors:
        _require(header, "chunk", CHUNK_COLORS, path)
    wrong = [p.name for p in vertex_el.properties if p.name in PACKED and p.type not in ("u4", "i4")]
    if wrong:
        raise DriveFormatError(path, f"{', '.join(wrong)}: expected 32-bit integer (uint) properties")
    n = vertex_el.count
    if n == 0:
        raise DriveFormatError(path, "no splats: the vertex element has 0 rows")
    if chunk_el.count != -(-n // CHUNK_SIZE):
        raise DriveFormatError(path, f"{chunk_el.count} chunks for {n} splats; expected "
                               f"{-(-n // CHUNK_SIZE)} (one per {CHUNK_SIZE})")
    sh_el = header.element("sh")
    if sh_el is not None:
        rest = [p for p in sh_el.names if p.startswith("f_rest_")]
        if len(rest) not in _SH_COUNTS:
            raise DriveFormatError(path, f"element 'sh' has {len(rest)} f_rest properties; expected 9, 24 or 45")
        _require(header, "sh", tuple(f"f_rest_{i}" for i in range(len(rest))), path)
        if sh_el.count != n:
            raise DriveFormatError(path, f"element 'sh' has {sh_el.count} rows for {n} splats")
    rows = read_ply_elements(data, header, path)

    chunks = rows["chunk"]
    names = CHUNK_BOUNDS + (CHUNK_COLORS if has_colors else ())
    with np.errstate(invalid="ignore"):  # signalling NaNs warn when cast; they are rejected next
        table = np.stack([np.asarray(chunks[p], dtype=np.float64) for p in names], axis=1)
    if not np.all(np.isfinite(table)):
        raise DriveFormatError(path, "NaN or infinite values in the chunk bounds")
    per_splat = table[np.arange(n) // CHUNK_SIZE]  # (N, 12 or 18)

    verts = rows["vertex"]
    pos_w, rot_w, scale_w, color_w = (_words(verts, p, path) for p in PACKED)

    def unpack111011(words: np.ndarray, lo: int) -> np.ndarray:
        t = np.stack([_unorm(words, 21, 11), _unorm(words, 11, 10), _unorm(words, 0, 11)], axis=1)
        return _lerp(per_splat[:, lo:lo + 3], per_splat[:, lo + 3:lo + 6], t)

    rgb = np.stack([_unorm(color_w, s, 8) for s in (24, 16, 8)], axis=1)
    if has_colors:
        rgb = _lerp(per_splat[:, 12:15], per_splat[:, 15:18], rgb)
    k = 1
    sh_rest = np.zeros((n, 0, 3))
    if sh_el is not None:
        k = _SH_COUNTS[len(rest)]
        q = np.stack([np.asarray(rows["sh"][f"f_rest_{i}"], dtype=np.float64) for i in range(3 * (k - 1))], axis=1)
        if not (np.all(q >= 0) and np.all(q <= 255)):
            raise DriveFormatError(path, "element 'sh': values outside 0..255")
        q = np.floor(q)
        unit = np.where(q == 0, 0.0, np.where(q == 255, 1.0, (q + 0.5) / 256.0))
        sh_rest = ((unit - 0.5) * 8.0).reshape(n, 3, k - 1).transpose(0, 2, 1)
    sh = np.concatenate([((rgb - 0.5) / SH_C0)[:, None, :], sh_rest], axis=1)
    means = unpack111011(pos_w, 0)
    log_scales = unpack111011(scale_w, 6)
    if any(np.abs(a).max() >= np.finfo(np.float32).max for a in (means, log_scales, sh)):
        raise DriveFormatError(path, "decoded values overflow float32 (absurd chunk bounds)")
    return Gaussians(
        means=means,
        log_scales=log_scales,
        quats=_unpack_rotation(rot_w),
        opacity_logits=byte_opacity_logits(color_w & np.uint32(0xFF)),
        sh=sh,
    )


# ----------------------------------------------------------------------------- writing
def _to_unorm(t: np.ndarray, bits: int) -> np.ndarray:
    top = (1 << bits) - 1
    return np.clip(np.floor(t * top + 0.5), 0, top).astype(np.uint64)


def _normalise(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = hi - lo
    return np.where(span > 1e-5, (x - lo) / np.where(span > 1e-5, span, 1.0), 0.0)


def _pack111011(t: np.ndarray) -> np.ndarray:
    return (_to_unorm(t[:, 0], 11) << 21) | (_to_unorm(t[:, 1], 10) << 11) | _to_unorm(t[:, 2], 11)


def _pack_rotation(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    which = np.argmax(np.abs(q), axis=1)
    q = np.where(q[np.arange(len(q)), which][:, None] < 0, -q, q)
    word = which.astype(np.uint64)
    for slot in range(4):
        pass_through = which != slot
        value = _to_unorm(q[:, slot] / np.sqrt(2.0) + 0.5, 10)
        word = np.where(pass_through, (word << 10) | value, word)
    return word


def encode_compressed_ply(g: Gaussians, chunk_colors: bool = True, byte_order: str = "<") -> bytes:
    """Bytes of a compressed PLY holding `g`, in its own splat order (a chunk is 256 consecutive
    splats, so spatially ordered inputs quantise finer); SH rest bands go to an `sh` element.
    chunk_colors=False writes the older layout without per-chunk colour ranges."""
    n = len(g)
    n_chunks = -(-n // CHUNK_SIZE)
    idx = np.arange(n) // CHUNK_SIZE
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
    alpha = _to_unorm(g.opacities.astype(np.float64), 8)
    color_word = (_to_unorm(col[:, 0], 8) << 24) | (_to_unorm(col[:, 1], 8) << 16) | (_to_unorm(col[:, 2], 8) << 8) | alpha
    words = np.stack([_pack111011(pos), _pack_rotation(g.quats.astype(np.float64)),
                      _pack111011(sc), color_word], axis=1).astype(np.uint32)

    chunk_props = list(CHUNK_BOUNDS + (CHUNK_COLORS if chunk_colors else ()))
    fmt = "binary_little_endian" if byte_order == "<" else "binary_big_endian"
    head = ["ply", f"format {fmt} 1.0", "comment DRiVE Studio", f"element chunk {n_chunks}"]
    head += [f"property float {p}" for p in chunk_props]
    head += [f"element vertex {n}"] + [f"property uint {p}" for p in
                                      PACKED]
    k = g.sh.shape[1]
    body = [np.asarray(table).astype(byte_order + "f4").tobytes(), words.astype(byte_order + "u4").tobytes()]
    if k > 1:
        rest = g.sh[:, 1:, :].astype(np.float64).transpose(0, 2, 1).reshape(n, 3 * (k - 1))  # channel-major
        head += [f"element sh {n}"] + [f"property uchar f_rest_{i}" for i in range(3 * (k - 1))]
        body.append(np.clip(np.trunc((rest / 8.0 + 0.5) * 256.0), 0, 255).astype(np.uint8).tobytes())
    head += ["end_header", ""]
    return "\n".join(head).encode("ascii") + b"".join(body)


def write_compressed_ply(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` atomically as a compressed PLY (see `encode_compressed_ply`)."""
    write_atomic(path, [encode_compressed_ply(g)])

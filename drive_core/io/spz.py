"""Niantic SPZ files (read versions 1-4, write 2-4).

Versions 1-3 are one gzip stream: a 16-byte header `magic u32 = 0x5053474e ("NGSP"), version
u32, numPoints u32, shDegree u8, fractionalBits u8, flags u8, reserved u8`, then the attribute
blocks one after the other. Version 4 is a 32-byte plain header (the same fields, then
`numStreams u8, tocByteOffset u32, 12 reserved bytes`), optional extension records up to
tocByteOffset, a table of `numStreams` (compressed u64, uncompressed u64) pairs and one zstd
stream per block (the SH block is absent for degree 0). All little-endian. Blocks, per splat:

* positions: 3 x 24-bit signed fixed point with `fractionalBits` fraction bits (version 1:
  3 x float16);
* alphas: u8, sigmoid(opacity) * 255;
* colours: 3 x u8, DC * (0.15 * 255) + 127.5 (0.15 rather than C0 keeps out-of-gamut colours);
* scales: 3 x u8, (log scale + 10) * 16;
* rotations: version 2: 3 x u8 = (x, y, z) * 127.5 + 127.5 of the unit quaternion with w >= 0,
  w rebuilt; versions 3-4: one u32, bits 30-31 the index (in x, y, z, w order) of the largest
  component (made positive), then the other three in that order, 10 bits each from bit 20 down:
  a sign bit and 9 bits of |c| / (1/sqrt 2) * 511;
* SH: (K - 1) x 3 u8 per splat, coefficient-major with the colour channel inner, (v - 128) / 128.
  Writers round to buckets of 8 (degree 1) and 16 (degrees 2-3); a degree-4 file's band 4 is
  dropped on reading.

SPZ stores the axes right-up-back, PLY files (and this library, which reads PLY coordinates as
they are) right-down-front: like Niantic's own tools and splat-transform, reading flips y and z
(a half turn about x, which also turns the quaternions and SH) and writing flips them back, so
PLY -> SPZ -> PLY keeps the coordinates.

Every size a header declares is checked against the file's size before anything is allocated or
decompressed, and the decompressed size is capped at what the header declares.
"""

from __future__ import annotations

import gzip
import os
import struct
import warnings
import zlib

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.ply import check_writable, read_file_bytes
from drive_core.io.splat import byte_opacity_logits

MAGIC = 0x5053474E
COLOR_SCALE = 0.15
_LEGACY_HEADER = struct.Struct("<IIIBBBB")
_HEADER_V4 = struct.Struct("<IIIBBBBI12s")
_SH_REST = {0: 0, 1: 3, 2: 8, 3: 15, 4: 24}  # SH degree -> coefficients per channel after DC
_MAX_POINTS = 2**31 - 1
_ZSTD_RATIO = 1024  # bound on numPoints * 9 / file size, as Niantic's loader uses
_DEFLATE_RATIO = 1032  # the most deflate can expand
_EXTENSION_SLACK = 1 << 20  # trailing extension records a legacy stream may hold
#: A half turn about x: SPZ's right-up-back axes <-> PLY's right-down-front.
AXIS_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
#: Quantisation of SH coefficients the writer uses: bucket sizes in 1/128 steps.
SH1_BUCKET, SH_REST_BUCKET = 8, 16


def _block_sizes(n: int, degree: int, version: int) -> list[tuple[str, int]]:
    """(name, bytes) of the attribute blocks of `n` splats in file order."""
    return [("positions", n * (6 if version == 1 else 9)), ("alphas", n), ("colors", 3 * n), ("scales", 3 * n),
            ("rotations", n * (3 if version <= 2 else 4)), ("sh", 3 * n * _SH_REST[degree])]


def _check_header(path, version: int, n: int, degree: int) -> None:
    if not 1 <= version <= 4:
        raise DriveFormatError(path, f"SPZ version {version} is not supported (1 to 4)")
    if n == 0:
        raise DriveFormatError(path, "no splats: the header declares 0 points")
    if n > _MAX_POINTS:
        raise DriveFormatError(path, f"the header declares {n} points, more than an SPZ file can hold")
    if degree not in _SH_REST:
        raise DriveFormatError(path, f"SH degree {degree} is not valid (0 to 4)")


# ----------------------------------------------------------------------------- containers
def _legacy_blocks(data: bytes, path) -> tuple[dict, dict[str, bytes]]:
    """(header fields, blocks) of a gzip-compressed version 1-3 file."""
    inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)
    try:
        head = inflater.decompress(data, _LEGACY_HEADER.size)
    except zlib.error as exc:
        raise DriveFormatError(path, f"corrupt gzip stream: {exc}") from None
    if len(head) < _LEGACY_HEADER.size:
        raise DriveFormatError(path, "truncated: the gzip stream ends inside the SPZ header")
    magic, version, n, degree, bits, flags, _ = _LEGACY_HEADER.unpack(head)
    if magic != MAGIC:
        raise DriveFormatError(path, "not an SPZ file (the gzip stream does not start with NGSP)")
    _check_header(path, version, n, degree)
    if version == 4:
        raise DriveFormatError(path, "version 4 SPZ data inside a gzip stream (version 4 files are not gzipped)")
    sizes = _block_sizes(n, degree, version)
    total = sum(size for _, size in sizes)
    if total > _DEFLATE_RATIO * len(data) + 1024:
        raise DriveFormatError(path, f"the header declares {n} points ({total} bytes), more than "
                               f"{len(data)} compressed bytes can hold (truncated or corrupt)")
    slack = _EXTENSION_SLACK if flags & 0x2 else 0
    try:
        body = inflater.decompress(inflater.unconsumed_tail, total + slack + 1)
    except zlib.error as exc:
        raise DriveFormatError(path, f"corrupt gzip stream: {exc}") from None
    if len(body) < total:
        raise DriveFormatError(path, f"truncated: {n} points need {total} bytes of data, the stream holds {len(body)}")
    if len(body) > total + slack:
        raise DriveFormatError(path, f"the stream holds more data than the {n} points the header declares")
    if not inflater.eof:
        raise DriveFormatError(path, "truncated: the gzip stream does not end")
    return dict(version=version, n=n, degree=degree, bits=bits), _split(body, sizes)


def _split(body: bytes, sizes: list[tuple[str, int]]) -> dict[str, bytes]:
    blocks, offset = {}, 0
    for name, size in sizes:
        blocks[name] = body[offset:offset + size]
        offset += size
    return blocks


def _zstd():
    try:
        import zstandard
    except ImportError:
        return None
    return zstandard


def _v4_blocks(data: bytes, path) -> tuple[dict, dict[str, bytes]]:
    """(header fields, blocks) of a version 4 file (zstd streams)."""
    if len(data) < _HEADER_V4.size:
        raise DriveFormatError(path, f"truncated: {len(data)} bytes, shorter than the 32-byte SPZ header")
    _, version, n, degree, bits, _flags, n_streams, toc, _ = _HEADER_V4.unpack_from(data)
    _check_header(path, version, n, degree)
    if version != 4:
        raise DriveFormatError(path, f"an uncompressed SPZ header must be version 4, not {version}")
    if n * 9 > len(data) * _ZSTD_RATIO:
        raise DriveFormatError(path, f"the header declares {n} points, more than {len(data)} bytes can hold")
    sizes = [(name, size) for name, size in _block_sizes(n, degree, version) if size]
    if n_streams != len(sizes):
        raise DriveFormatError(path, f"{n_streams} streams; {len(sizes)} expected for SH degree {degree}")
    if toc < _HEADER_V4.size or toc + 16 * n_streams > len(data):
        raise DriveFormatError(path, f"the stream table at byte {toc} lies outside the file")
    table = np.frombuffer(data, "<u8", 2 * n_streams, toc).reshape(n_streams, 2)
    offset = toc + 16 * n_streams
    zstandard = _zstd()
    if zstandard is None:
        raise DriveFormatError(path, "SPZ version 4 uses zstd compression; install the 'zstandard' package to read it")
    blocks = {}
    for (name, size), (packed, unpacked) in zip(sizes, table.tolist()):
        if unpacked != size:
            raise DriveFormatError(path, f"stream {name!r} declares {unpacked} bytes; {n} points need {size}")
        if packed > len(data) - offset:
            raise DriveFormatError(path, f"truncated: stream {name!r} runs past the end of the file")
        try:
            out = zstandard.ZstdDecompressor().decompress(data[offset:offset + packed], max_output_size=size)
        except zstandard.ZstdError as exc:
            raise DriveFormatError(path, f"stream {name!r}: corrupt zstd data ({exc})") from None
        if len(out) != size:
            raise DriveFormatError(path, f"stream {name!r} holds {len(out)} bytes; {size} expected")
        blocks[name] = out
        offset += packed
    if offset != len(data):
        raise DriveFormatError(path, f"{len(data) - offset} bytes after the last stream")
    blocks.setdefault("sh", b"")
    return dict(version=version, n=n, degree=degree, bits=bits), blocks


# ----------------------------------------------------------------------------- decoding
def _positions(raw: bytes, n: int, version: int, bits: int) -> np.ndarray:
    if version == 1:
        return np.frombuffer(raw, "<f2").reshape(n, 3).astype(np.float64)
    b = np.frombuffer(raw, np.uint8).reshape(n, 3, 3).astype(np.int32)
    fixed = b[..., 0] | (b[..., 1] << 8) | (b[..., 2] << 16)
    fixed = np.where(fixed & 0x800000, fixed - (1 << 24), fixed)
    return fixed / float(1 << bits)


def _rotations(raw: bytes, n: int, version: int) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z)."""
    if version <= 2:
        xyz = np.frombuffer(raw, np.uint8).reshape(n, 3) / 127.5 - 1.0
        w = np.sqrt(np.maximum(0.0, 1.0 - np.sum(xyz * xyz, axis=1)))
        return np.concatenate([w[:, None], xyz], axis=1)
    words = np.frombuffer(raw, "<u4").astype(np.int64)
    largest = words >> 30
    xyzw = np.zeros((n, 4))
    for slot in range(4):
        rows = largest == slot
        comp = words[rows]
        for i in (3, 2, 1, 0):
            if i == slot:
                continue
            magnitude = (comp & 511) / 511.0 * np.sqrt(0.5)
            xyzw[rows, i] = np.where((comp >> 9) & 1, -magnitude, magnitude)
            comp = comp >> 10
        xyzw[rows, slot] = np.sqrt(np.maximum(0.0, 1.0 - np.sum(xyzw[rows] ** 2, axis=1)))
    return xyzw[:, [3, 0, 1, 2]]


def decode_spz(data: bytes, path) -> Gaussians:
    """Gaussians from the bytes of an SPZ file (any version), in PLY axes."""
    if data[:2] == b"\x1f\x8b":
        head, blocks = _legacy_blocks(data, path)
    elif len(data) >= 4 and struct.unpack_from("<I", data)[0] == MAGIC:
        head, blocks = _v4_blocks(data, path)
    else:
        raise DriveFormatError(path, "not an SPZ file (neither a gzip stream nor an NGSP header)")
    n, degree, version = head["n"], head["degree"], head["version"]
    means = _positions(blocks["positions"], n, version, head["bits"])
    if not np.all(np.isfinite(means)):
        raise DriveFormatError(path, "NaN or infinite positions")
    rest = _SH_REST[degree]
    sh_rest = (np.frombuffer(blocks["sh"], np.uint8).reshape(n, rest, 3).astype(np.float64) - 128.0) / 128.0
    if degree == 4:
        warnings.warn(f"{path}: SH band 4 dropped (SH degree 3 is the highest supported)", stacklevel=3)
        sh_rest = sh_rest[:, :15]
    colors = np.frombuffer(blocks["colors"], np.uint8).reshape(n, 3)
    dc = (colors / 255.0 - 0.5) / COLOR_SCALE
    g = Gaussians(
        means=means,
        log_scales=np.frombuffer(blocks["scales"], np.uint8).reshape(n, 3) / 16.0 - 10.0,
        quats=_rotations(blocks["rotations"], n, version),
        opacity_logits=byte_opacity_logits(np.frombuffer(blocks["alphas"], np.uint8)),
        sh=np.concatenate([dc[:, None, :], sh_rest], axis=1),
    )
    return g.transformed(AXIS_FLIP)


def read_spz(path: str | os.PathLike) -> Gaussians:
    """Read an SPZ file (versions 1-4; version 4 needs the `zstandard` package)."""
    return decode_spz(read_file_bytes(path), path)


# ----------------------------------------------------------------------------- encoding
def _fractional_bits(means: np.ndarray) -> int:
    """12 (the reference writer's choice) or fewer, so every coordinate fits 24 bits."""
    extent = float(np.abs(means).max())
    bits = 12
    while bits > 0 and extent * (1 << bits) >= (1 << 23) - 1:
        bits -= 1
    if extent * (1 << bits) >= (1 << 23) - 1:
        raise DriveValueError(f"coordinates up to {extent:g} do not fit SPZ's 24-bit positions")
    return bits


def _u8(values: np.ndarray) -> np.ndarray:
    return np.clip(np.round(values), 0, 255).astype(np.uint8)


def _pack_rotations(quats: np.ndarray, version: int) -> bytes:
    """quats: (N, 4) unit (w, x, y, z) -> the rotation block."""
    xyzw = quats[:, [1, 2, 3, 0]].astype(np.float64)
    if version == 2:
        xyzw = np.where(xyzw[:, 3:] < 0, -xyzw, xyzw)
        return _u8(xyzw[:, :3] * 127.5 + 127.5).tobytes()
    largest = np.argmax(np.abs(xyzw), axis=1)
    xyzw = np.where(np.take_along_axis(xyzw, largest[:, None], 1) < 0, -xyzw, xyzw)
    word = largest.astype(np.uint32)
    for i in range(4):
        others = largest != i
        magnitude = np.minimum(np.floor(511.0 * np.abs(xyzw[:, i]) / np.sqrt(0.5) + 0.5), 511).astype(np.uint32)
        field = ((xyzw[:, i] < 0).astype(np.uint32) << np.uint32(9)) | magnitude
        word = np.where(others, (word << np.uint32(10)) | field, word)
    return word.astype("<u4").tobytes()


def _quantise_sh(values: np.ndarray, bucket: int) -> np.ndarray:
    q = np.round(values.astype(np.float64) * 128.0) + 128.0
    q = np.floor((q + bucket // 2) / bucket) * bucket
    return np.clip(q, 0, 255).astype(np.uint8)


def spz_bytes(g: Gaussians, version: int = 3) -> bytes:
    """The bytes of `g` as an SPZ file of `version` (2, 3 or 4; 4 needs `zstandard`)."""
    if version not in (2, 3, 4):
        raise DriveValueError(f"SPZ version {version} cannot be written (2, 3 or 4)")
    check_writable(g)
    g = g.transformed(AXIS_FLIP)
    n, degree = len(g), g.sh_degree
    bits = _fractional_bits(g.means)
    fixed = np.round(g.means.astype(np.float64) * (1 << bits)).astype(np.int64) & 0xFFFFFF
    positions = np.stack([fixed & 0xFF, (fixed >> 8) & 0xFF, fixed >> 16], axis=-1).astype(np.uint8)
    rest = g.sh[:, 1:, :].astype(np.float64)
    sh = np.empty(rest.shape, dtype=np.uint8)
    sh[:, :3] = _quantise_sh(rest[:, :3], SH1_BUCKET)
    sh[:, 3:] = _quantise_sh(rest[:, 3:], SH_REST_BUCKET)
    blocks = [positions.tobytes(), _u8(g.opacities.astype(np.float64) * 255.0).tobytes(),
              _u8(g.sh[:, 0, :].astype(np.float64) * (COLOR_SCALE * 255.0) + 127.5).tobytes(),
              _u8((g.log_scales.astype(np.float64) + 10.0) * 16.0).tobytes(),
              _pack_rotations(g.unit_quats, version), sh.tobytes()]
    if version < 4:
        head = _LEGACY_HEADER.pack(MAGIC, version, n, degree, bits, 0, 0)
        return gzip.compress(head + b"".join(blocks), mtime=0)
    zstandard = _zstd()
    if zstandard is None:
        raise DriveValueError("writing SPZ version 4 needs the 'zstandard' package (or write version 3)")
    streams = [b for b in blocks if b]
    packed = [zstandard.ZstdCompressor(level=12).compress(b) for b in streams]
    head = _HEADER_V4.pack(MAGIC, 4, n, degree, bits, 0, len(streams), _HEADER_V4.size, bytes(12))
    table = np.array([[len(p), len(s)] for p, s in zip(packed, streams)], "<u8").tobytes()
    return head + table + b"".join(packed)


def write_spz(path: str | os.PathLike, g: Gaussians, version: int = 3) -> None:
    """Write `g` as an SPZ file, atomically (version 3, gzip, by default: every reader has it)."""
    write_atomic(path, [spz_bytes(g, version)])

"""PlayCanvas SOG version 2: a `meta.json` and lossless WebP textures, zipped (`.sog`) or in a
folder (read from the `meta.json` path or its folder; written as a `.sog`).

Texture i-th pixel (row-major, RGBA) belongs to splat i; every texture is at least `count`
pixels (the writer: width = 4 * ceil(sqrt(count) / 4), height = 4 * ceil(count / width / 4)).

* `means`: `means_l.webp` (low bytes) and `means_u.webp` (high bytes) of 16-bit x, y, z;
  v = mins + (maxs - mins) * q / 65535 per axis is sign(p) * log(|p| + 1), so p = sign(v) * (exp(|v|) - 1).
* `quats`: RGB the three smaller components c of the unit quaternion (w, x, y, z) with the largest
  made positive, byte = 255 * (c * sqrt 2 * 0.5 + 0.5); A = 252 + index of the largest.
* `scales`: RGB index a 256-entry `codebook` of log scales.
* `sh0`: RGB index a 256-entry `codebook` of DC coefficients; A = sigmoid(opacity) * 255.
* `shN` (SH degree `bands` 1-3): `shN_labels.webp` R + 256 G is a palette entry (< `count`);
  `shN_centroids.webp`, 64 entries a row, entry e's coefficient j at pixel ((e mod 64) * K + j,
  e // 64) where K = 3, 8 or 15, RGB indexing the 256-entry `codebook` for the three channels.

The writer fits the codebooks by 1D k-means and, above 65,536 splats, the SH palette by k-means
(assigning in the 8 leading principal components), keeping the file's splat order.
Zip members are size-checked before they are read and textures before they are decoded.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.files import read_referenced_file
from drive_core.gaussians import Gaussians
from drive_core.io.ply import check_writable
from drive_core.io.splat import byte_opacity_logits

_SH_REST = {1: 3, 2: 8, 3: 15}  # bands -> coefficients per channel after DC
_META_LIMIT = 16 << 20  # bytes of meta.json
_PIXELS_PER_BYTE = 4096  # a texture decoding to more pixels per file byte is refused ...
_PIXEL_FLOOR = 1 << 22  # ... once it is larger than this
_PALETTE_LIMIT = 65536
_MAX_WEBP_SIDE = 16383
_SQRT2 = math.sqrt(2.0)


# ----------------------------------------------------------------------------- sources
class _Source:
    """The files of a SOG: members of a zip or files of a folder, each read with a size limit."""

    def __init__(self, path: Path):
        self.path = path
        self.zip: zipfile.ZipFile | None = None
        self.folder = path.parent if path.name.lower().endswith(".json") else path
        if path.is_file() and not path.name.lower().endswith(".json"):
            try:
                self.zip = zipfile.ZipFile(path)
                self.size = path.stat().st_size
            except (OSError, zipfile.BadZipFile, ValueError, EOFError, NotImplementedError) as exc:
                raise DriveFormatError(path, f"not a SOG zip archive ({exc})") from None
            self.meta_name = "meta.json"
        else:
            self.meta_name = path.name if path.name.lower().endswith(".json") else "meta.json"

    def read(self, name: str, limit: int) -> bytes:
        if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
            raise DriveFormatError(self.path, f"file name {name!r} in meta.json is not a plain file name")
        if self.zip is not None:
            try:
                info = self.zip.getinfo(name)
            except KeyError:
                raise DriveFormatError(self.path, f"the archive has no {name!r}") from None
            if info.file_size > min(limit, 8 * self.size + (1 << 20)):
                raise DriveFormatError(self.path, f"{name!r} declares {info.file_size} bytes uncompressed, too many "
                                       f"for a {self.size}-byte archive")
            try:
                return self.zip.read(info)
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError, NotImplementedError) as exc:
                raise DriveFormatError(self.path, f"cannot read {name!r} from the archive: {exc}") from None
        data = read_referenced_file(self.folder / self.meta_name, name, "texture", limit + 1)
        if len(data) > limit:
            raise DriveFormatError(self.path, f"{name!r} is larger than {limit} bytes")
        return data


# ----------------------------------------------------------------------------- reading
def _texture(src: _Source, name: str, min_pixels: int, what: str) -> np.ndarray:
    """(pixels, 4) uint8 RGBA of WebP `name` (row-major), at least `min_pixels` of them."""
    from PIL import Image

    data = src.read(name, 1 << 30)
    try:
        with Image.open(io.BytesIO(data), formats=["WEBP"]) as image:
            w, h = image.size
            pixels = w * h
            if pixels < min_pixels:
                raise DriveFormatError(src.path, f"{what} texture {name!r} has {pixels} pixels, fewer than {min_pixels}")
            if pixels > max(_PIXEL_FLOOR, _PIXELS_PER_BYTE * len(data), 4 * min_pixels + 65536):
                raise DriveFormatError(src.path, f"{what} texture {name!r} is {w}x{h} from {len(data)} bytes "
                                       "(a decompression bomb?)")
            rgba = np.asarray(image.convert("RGBA"), dtype=np.uint8)
    except DriveFormatError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise DriveFormatError(src.path, f"{what} texture {name!r} is not a valid WebP image: {exc}") from None
    return rgba.reshape(-1, 4)


def _numbers(src: _Source, value, length: int | None, what: str) -> np.ndarray:
    if not isinstance(value, list) or (length is not None and len(value) != length) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise DriveFormatError(src.path, f"meta.json: {what} must be a list of {length or 'some'} numbers")
    out = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise DriveFormatError(src.path, f"meta.json: {what} holds NaN or infinity")
    return out


def _section(src: _Source, meta: dict, key: str, files: int) -> dict:
    section = meta.get(key)
    if not isinstance(section, dict) or not isinstance(section.get("files"), list) or len(section["files"]) < files:
        raise DriveFormatError(src.path, f"meta.json: {key!r} must be an object with {files} file name(s)")
    return section


def _read_meta(src: _Source) -> tuple[dict, int]:
    try:
        meta = json.loads(src.read(src.meta_name, _META_LIMIT).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise DriveFormatError(src.path, f"meta.json is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise DriveFormatError(src.path, "meta.json must hold an object")
    version = meta.get("version")
    if version != 2:
        raise DriveFormatError(src.path, f"SOG version {version!r} is not supported (version 2 only)")
    count = meta.get("count")
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise DriveFormatError(src.path, f"meta.json: count must be a positive integer, got {count!r}")
    if count > _MAX_WEBP_SIDE ** 2:
        raise DriveFormatError(src.path, f"meta.json: count {count} exceeds what WebP textures can hold")
    return meta, count


def _inverse_log(v: np.ndarray) -> np.ndarray:
    return np.sign(v) * np.expm1(np.abs(v))


def _quaternions(src: _Source, rgba: np.ndarray) -> np.ndarray:
    """(N, 4) RGBA -> (N, 4) quaternions (w, x, y, z)."""
    tag = rgba[:, 3].astype(np.int64) - 252
    if np.any((tag < 0) | (tag > 3)):
        raise DriveFormatError(src.path, "quats texture: alpha values outside 252..255")
    small = (rgba[:, :3] / 255.0 * 2.0 - 1.0) / _SQRT2
    q = np.zeros((len(rgba), 4))
    for slot in range(4):
        rows = tag == slot
        q[np.ix_(rows, [i for i in range(4) if i != slot])] = small[rows]
    q[np.arange(len(q)), tag] = np.sqrt(np.maximum(0.0, 1.0 - np.sum(q * q, axis=1)))
    return q


def _codebook(src: _Source, section: dict, what: str) -> np.ndarray:
    return _numbers(src, section.get("codebook"), 256, f"{what} codebook")


def _sh_rest(src: _Source, meta: dict, count: int) -> np.ndarray:
    """(N, K - 1, 3) SH coefficients after DC (K - 1 = 0 without `shN`)."""
    if "shN" not in meta:
        return np.zeros((count, 0, 3))
    section = _section(src, meta, "shN", 2)
    bands, palette = section.get("bands"), section.get("count")
    if bands not in _SH_REST:
        raise DriveFormatError(src.path, f"meta.json: shN bands must be 1, 2 or 3, got {bands!r}")
    if not isinstance(palette, int) or isinstance(palette, bool) or not 1 <= palette <= _PALETTE_LIMIT:
        raise DriveFormatError(src.path, f"meta.json: shN count must be 1..{_PALETTE_LIMIT}, got {palette!r}")
    k = _SH_REST[bands]
    codebook = _codebook(src, section, "shN")
    labels = _texture(src, section["files"][1], count, "shN labels")[:count]
    label = labels[:, 0].astype(np.int64) | (labels[:, 1].astype(np.int64) << 8)
    if label.max() >= palette:
        raise DriveFormatError(src.path, f"shN labels texture: palette entry {label.max()} of a {palette}-entry palette")
    rows = -(-palette // 64)
    centroids = _texture(src, section["files"][0], 1, "shN centroids")
    if len(centroids) < rows * 64 * k:
        raise DriveFormatError(src.path, f"shN centroids texture has {len(centroids)} pixels; a {palette}-entry "
                               f"palette of {k} coefficients needs {rows * 64 * k}")
    entries = codebook[centroids[: rows * 64 * k, :3]].reshape(rows * 64, k, 3)
    return entries[label]


def read_sog(path: str | os.PathLike) -> Gaussians:
    """Read a SOG: a `.sog` zip, a `meta.json` file, or a folder holding one."""
    src = _Source(Path(path))
    try:
        meta, n = _read_meta(src)
        means = _section(src, meta, "means", 2)
        lo = _texture(src, means["files"][0], n, "means")[:n, :3].astype(np.float64)
        hi = _texture(src, means["files"][1], n, "means")[:n, :3].astype(np.float64)
        mins, maxs = _numbers(src, means.get("mins"), 3, "means mins"), _numbers(src, means.get("maxs"), 3, "means maxs")
        logged = mins + (maxs - mins) * (lo + 256.0 * hi) / 65535.0
        quats = _quaternions(src, _texture(src, _section(src, meta, "quats", 1)["files"][0], n, "quats")[:n])
        scales = _section(src, meta, "scales", 1)
        log_scales = _codebook(src, scales, "scales")[_texture(src, scales["files"][0], n, "scales")[:n, :3]]
        sh0 = _section(src, meta, "sh0", 1)
        colour = _texture(src, sh0["files"][0], n, "sh0")[:n]
        dc = _codebook(src, sh0, "sh0")[colour[:, :3]]
        sh = np.concatenate([dc[:, None, :], _sh_rest(src, meta, n)], axis=1)
        means = _inverse_log(logged)
        if not all(np.all(np.abs(a) < np.finfo(np.float32).max) for a in (means, log_scales, sh)):
            raise DriveFormatError(src.path, "decoded values overflow float32 (absurd mins, maxs or codebooks)")
        return Gaussians(means=means, log_scales=log_scales, quats=quats,
                         opacity_logits=byte_opacity_logits(colour[:, 3]), sh=sh)
    finally:
        if src.zip is not None:
            src.zip.close()


def is_sog_folder(path: str | os.PathLike) -> bool:
    """True for a folder holding a meta.json (a SOG written unzipped)."""
    return Path(path).is_dir() and (Path(path) / "meta.json").is_file()


# ----------------------------------------------------------------------------- writing
def fit_codebook(values: np.ndarray, size: int = 256, iterations: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """1D k-means with the first and last entries pinned to the smallest and largest value, so
    every value lies between two entries: (codebook (size,) ascending float32, labels
    (values.shape) uint8, each the nearest entry)."""
    flat = values.astype(np.float64).ravel()
    centres = np.quantile(flat, np.linspace(0.0, 1.0, size))
    for _ in range(iterations):
        labels = _nearest(centres, flat)
        sums = np.bincount(labels, flat, minlength=size)
        counts = np.bincount(labels, minlength=size)
        centres = np.where(counts > 0, sums / np.maximum(counts, 1), centres)
        centres[0], centres[-1] = flat.min(), flat.max()
        centres.sort()
    centres = centres.astype(np.float32)
    return centres, _nearest(centres.astype(np.float64), flat).astype(np.uint8).reshape(values.shape)


def _nearest(centres: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """Index of the nearest of the ascending `centres` for each value."""
    edges = (centres[1:] + centres[:-1]) / 2.0
    return np.searchsorted(edges, flat)


def _palette(rest: np.ndarray, seed: int = 0, iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(centroids (P, D), labels (N,)) of the flattened SH rest vectors (N, D): the vectors
    themselves up to 65,536 splats, else k-means with 65,536 centroids."""
    if len(rest) <= _PALETTE_LIMIT:
        return rest, np.arange(len(rest))
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    centroids = rest[rng.choice(len(rest), _PALETTE_LIMIT, replace=False)].astype(np.float64)
    mean = rest.mean(axis=0)
    basis = np.linalg.svd(rest[rng.choice(len(rest), min(len(rest), 20000), replace=False)] - mean,
                          full_matrices=False)[2][:8].T
    projected = (rest - mean) @ basis
    for _ in range(iterations):
        labels = cKDTree((centroids - mean) @ basis).query(projected)[1]
        counts = np.bincount(labels, minlength=len(centroids))
        for d in range(rest.shape[1]):
            sums = np.bincount(labels, rest[:, d], minlength=len(centroids))
            centroids[:, d] = np.where(counts > 0, sums / np.maximum(counts, 1), centroids[:, d])
    return centroids, cKDTree((centroids - mean) @ basis).query(projected)[1]


def _webp(rgba: np.ndarray, width: int, multiple: int = 4) -> bytes:
    """Lossless WebP of (pixels, 4) uint8 rows, `width` pixels a row, padded with zeros to a
    height that is a multiple of `multiple`."""
    from PIL import Image

    height = multiple * -(-len(rgba) // (width * multiple))
    full = np.zeros((width * height, 4), dtype=np.uint8)
    full[: len(rgba)] = rgba
    out = io.BytesIO()
    Image.fromarray(full.reshape(height, width, 4), "RGBA").save(out, "WEBP", lossless=True, exact=True, quality=100)
    return out.getvalue()


def _quat_pixels(quats: np.ndarray) -> np.ndarray:
    q = quats.astype(np.float64)
    largest = np.argmax(np.abs(q), axis=1)
    q = np.where(np.take_along_axis(q, largest[:, None], 1) < 0, -q, q)
    out = np.empty((len(q), 4), dtype=np.uint8)
    for slot in range(4):
        rows = largest == slot
        small = q[np.ix_(rows, [i for i in range(4) if i != slot])]
        out[rows, :3] = np.clip(np.round(255.0 * (small * _SQRT2 * 0.5 + 0.5)), 0, 255)
        out[rows, 3] = 252 + slot
    return out


def sog_files(g: Gaussians) -> dict[str, bytes]:
    """The files of a SOG of `g`: meta.json and the WebP textures."""
    check_writable(g)
    n = len(g)
    if n > _MAX_WEBP_SIDE ** 2 // 2:
        raise DriveValueError(f"{n} splats are more than SOG textures hold")
    width = 4 * math.ceil(math.sqrt(n) / 4)
    files: dict[str, bytes] = {}
    logged = np.sign(g.means.astype(np.float64)) * np.log1p(np.abs(g.means.astype(np.float64)))
    mins, maxs = logged.min(axis=0), logged.max(axis=0)
    q = np.round(65535.0 * (logged - mins) / np.where(maxs > mins, maxs - mins, 1.0)).astype(np.uint16)
    opaque = np.full((n, 1), 255, dtype=np.uint8)
    files["means_l.webp"] = _webp(np.concatenate([(q & 0xFF).astype(np.uint8), opaque], axis=1), width)
    files["means_u.webp"] = _webp(np.concatenate([(q >> 8).astype(np.uint8), opaque], axis=1), width)
    files["quats.webp"] = _webp(_quat_pixels(g.unit_quats), width)
    scale_book, scale_labels = fit_codebook(g.log_scales)
    files["scales.webp"] = _webp(np.concatenate([scale_labels, opaque], axis=1), width)
    dc_book, dc_labels = fit_codebook(g.sh[:, 0, :])
    alpha = np.clip(np.round(g.opacities.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)[:, None]
    files["sh0.webp"] = _webp(np.concatenate([dc_labels, alpha], axis=1), width)
    meta = {
        "version": 2, "asset": {"generator": "DRiVE Studio"}, "count": n,
        "means": {"mins": mins.tolist(), "maxs": maxs.tolist(), "files": ["means_l.webp", "means_u.webp"]},
        "scales": {"codebook": scale_book.tolist(), "files": ["scales.webp"]},
        "quats": {"files": ["quats.webp"]},
        "sh0": {"codebook": dc_book.tolist(), "files": ["sh0.webp"]},
    }
    if g.sh_degree:
        k = _SH_REST[g.sh_degree]
        rest = g.sh[:, 1:, :].transpose(0, 2, 1).reshape(n, 3 * k)  # channel-major, as PLY's f_rest
        centroids, labels = _palette(rest)
        book, entries = fit_codebook(centroids.reshape(len(centroids), 3, k).transpose(0, 2, 1))  # (P, k, 3)
        rows = -(-len(centroids) // 64)
        pixels = np.zeros((rows * 64, k, 4), dtype=np.uint8)
        pixels[: len(centroids), :, :3] = entries
        pixels[: len(centroids), :, 3] = 255
        files["shN_centroids.webp"] = _webp(pixels.reshape(-1, 4), 64 * k, multiple=1)
        label_px = np.zeros((n, 4), dtype=np.uint8)
        label_px[:, 0], label_px[:, 1], label_px[:, 3] = labels & 0xFF, labels >> 8, 255
        files["shN_labels.webp"] = _webp(label_px, width)
        meta["shN"] = {"count": len(centroids), "bands": g.sh_degree, "codebook": book.tolist(),
                       "files": ["shN_centroids.webp", "shN_labels.webp"]}
    files["meta.json"] = json.dumps(meta).encode("utf-8")
    return files


def write_sog(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` as a zipped `.sog` (members stored: WebP is already compressed), atomically."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, data in sog_files(g).items():
            archive.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data)
    write_atomic(path, [out.getvalue()])

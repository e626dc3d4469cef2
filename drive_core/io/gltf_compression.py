"""Compressed glTF geometry: meshopt bufferViews and Draco primitives, decoded with checked sizes.

* `EXT_meshopt_compression` (and its Khronos twin `KHR_meshopt_compression`) compresses a whole
  bufferView: the extension names the buffer range holding the compressed bytes, the mode
  (ATTRIBUTES, TRIANGLES, INDICES), the filter (NONE, OCTAHEDRAL, QUATERNION, EXPONENTIAL; the
  Khronos extension adds COLOR) and the decoded layout, `count` elements of `byteStride` bytes,
  which must fill the parent bufferView exactly. The `meshopt` wheel decodes it.
* "Fallback" buffers hold the uncompressed bytes for readers without the extension, usually as a
  placeholder with no data: they are never loaded, and only compressed views may point into them.
* `KHR_draco_mesh_compression` compresses a whole primitive: the extension names a bufferView of
  Draco bytes and, per attribute semantic, the Draco attribute's unique id. The `DracoPy` wheel
  decodes it; the decoded arrays replace the primitive's accessors (which carry no data).

Sizes are checked against the compressed bytes before anything is allocated: a meshopt stream
cannot expand more than its codec allows (the attribute codec's cheapest block, an all-zero one,
costs 2 bits per byte column of up to 256 elements, so at most 1024x; the index codecs need at
least one byte per triangle or index). Every problem raises DriveFormatError naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drive_core.errors import DriveFormatError

MESHOPT_EXTENSIONS = ("EXT_meshopt_compression", "KHR_meshopt_compression")
DRACO_EXTENSION = "KHR_draco_mesh_compression"
_MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
_FILTERS = {"EXT_meshopt_compression": ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL"),
            "KHR_meshopt_compression": ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")}
ATTRIBUTE_EXPANSION = 1024  # decoded bytes per compressed byte, at most, in mode ATTRIBUTES
_DRACO_INTS = {1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16, 5: np.int32, 6: np.uint32}


def _extension(owner, names) -> tuple[str, dict] | None:
    """(name, object) of the first of `names` in a glTF object's extensions, else None."""
    extensions = getattr(owner, "extensions", None) or {}
    if not isinstance(extensions, dict):
        return None
    return next(((n, extensions[n]) for n in names if n in extensions), None)


def meshopt_extension(view) -> tuple[str, dict] | None:
    """(extension name, its object) when a bufferView is meshopt-compressed, else None."""
    return _extension(view, MESHOPT_EXTENSIONS)


def is_fallback(buffer) -> bool:
    """True for a buffer marked as a meshopt fallback (its bytes are never needed)."""
    found = _extension(buffer, MESHOPT_EXTENSIONS)
    return found is not None and isinstance(found[1], dict) and found[1].get("fallback") is True


def _count(ext: dict, key: str, what: str, path: Path, default: int | None = None) -> int:
    value = ext.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise DriveFormatError(path, f"{what}: {key} must be a non-negative integer, got {value!r}")
    return value


def _check_layout(path: Path, what: str, name: str, ext: dict, view) -> tuple[str, str, int, int]:
    """(mode, filter, count, byteStride) of a meshopt view, checked against the extension's rules."""
    mode, filt = ext.get("mode"), ext.get("filter", "NONE")
    if mode not in _MODES:
        raise DriveFormatError(path, f"{what}: unknown {name} mode {mode!r}")
    if filt not in _FILTERS[name]:
        raise DriveFormatError(path, f"{what}: unknown {name} filter {filt!r}")
    count, stride = _count(ext, "count", what, path), _count(ext, "byteStride", what, path)
    if mode == "ATTRIBUTES":
        ok = 0 < stride <= 256 and stride % 4 == 0 and (
            filt in ("NONE", "EXPONENTIAL") or stride == 8 or (stride == 4 and filt != "QUATERNION"))
    else:
        ok = stride in (2, 4) and filt == "NONE" and (mode != "TRIANGLES" or count % 3 == 0)
    if not ok:
        raise DriveFormatError(path, f"{what}: byteStride {stride}, count {count} and filter {filt} do not fit "
                                     f"mode {mode}")
    if view.byteStride is not None and view.byteStride != stride:
        raise DriveFormatError(path, f"{what}: byteStride {view.byteStride} differs from the extension's {stride}")
    if view.byteLength != count * stride:
        raise DriveFormatError(path, f"{what}: byteLength {view.byteLength} is not count {count} x byteStride "
                                     f"{stride} of its {name} data")
    return mode, filt, count, stride


def _fits(mode: str, count: int, stride: int, compressed: int) -> bool:
    """Whether `compressed` bytes can hold `count` elements of `stride` bytes in this mode."""
    if mode == "ATTRIBUTES":
        return count * stride <= ATTRIBUTE_EXPANSION * compressed
    if mode == "TRIANGLES":  # header byte, one code byte per triangle, 16-byte table
        return compressed >= 1 + count // 3 + 16
    return compressed >= 1 + count + 4  # header byte, one byte per index at least, 4-byte tail


def decode_meshopt_view(path: Path, index: int, view, buffers: tuple) -> bytes:
    """The decoded bytes (view.byteLength of them) of meshopt-compressed bufferView `index`.

    buffers: each buffer's bytes, None for a fallback buffer that was not loaded."""
    import meshopt

    name, ext = meshopt_extension(view)
    what = f"bufferView {index} ({name})"
    if not isinstance(ext, dict):
        raise DriveFormatError(path, f"{what}: the extension must be an object")
    mode, filt, count, stride = _check_layout(path, what, name, ext, view)
    source = ext.get("buffer")
    if not isinstance(source, int) or isinstance(source, bool) or not 0 <= source < len(buffers):
        raise DriveFormatError(path, f"{what}: compressed buffer {source!r} does not exist")
    data = buffers[source]
    if data is None:
        raise DriveFormatError(path, f"{what}: compressed data points into fallback buffer {source}")
    start, length = _count(ext, "byteOffset", what, path, 0), _count(ext, "byteLength", what, path)
    if start + length > len(data):
        raise DriveFormatError(path, f"{what}: compressed range {start}+{length} runs past the end of buffer "
                                     f"{source} ({len(data)} bytes; truncated?)")
    if count == 0:
        return b""
    if not _fits(mode, count, stride, length):
        raise DriveFormatError(path, f"{what}: {length} compressed bytes cannot hold {count} elements of {stride} "
                                     f"bytes")
    try:
        rows = meshopt.decode_gltf_buffer(data[start:start + length], count, stride, mode,
                                          None if filt == "NONE" else filt)
    except (ValueError, RuntimeError, MemoryError) as exc:
        raise DriveFormatError(path, f"{what}: cannot decode {mode} data ({exc})") from None
    out = np.ascontiguousarray(rows).tobytes()
    if len(out) != count * stride:
        raise DriveFormatError(path, f"{what}: decoded {len(out)} bytes instead of {count * stride}")
    return out


def draco_extension(primitive) -> dict | None:
    """The KHR_draco_mesh_compression object of a primitive, else None."""
    found = _extension(primitive, (DRACO_EXTENSION,))
    return None if found is None else found[1]


def _draco_values(attribute: dict) -> np.ndarray:
    """(n, components) array of a decoded Draco attribute, in its stored integer or float type."""
    data = np.asarray(attribute["data"])
    kind = _DRACO_INTS.get(attribute.get("data_type"))
    if kind is not None and data.dtype.kind in "iu":
        data = data.astype(kind, copy=False)
    return data.reshape(len(data), -1)


def decode_draco(path: Path, what: str, ext: dict, data: bytes, counts: dict[str, int],
                 n_indices: int | None) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Decode a Draco primitive: ({semantic: (V, components) array}, (3F,) uint32 indices or None).

    ext: the primitive's extension object; data: its bufferView's bytes; counts: each semantic's
    accessor count (every decoded attribute must have that many rows); n_indices: the indices
    accessor's count, or None for a primitive without indices."""
    import DracoPy

    ids = ext.get("attributes") if isinstance(ext, dict) else None
    if not isinstance(ids, dict) or not all(isinstance(v, int) and not isinstance(v, bool) for v in ids.values()):
        raise DriveFormatError(path, f"{what}: {DRACO_EXTENSION} attributes must map semantics to integer ids")
    try:
        decoded = DracoPy.decode(data)
    except Exception as exc:  # DracoPy raises its own exception types and RuntimeError for bad streams
        raise DriveFormatError(path, f"{what}: cannot decode Draco data ({type(exc).__name__}: {exc})") from None
    out = {}
    for semantic, uid in ids.items():
        attribute = decoded.get_attribute_by_unique_id(uid)
        if attribute is None:
            raise DriveFormatError(path, f"{what}: the Draco data has no attribute {uid} for {semantic}")
        values = _draco_values(attribute)
        if semantic in counts and len(values) != counts[semantic]:
            raise DriveFormatError(path, f"{what}: Draco {semantic} has {len(values)} values, its accessor "
                                         f"{counts[semantic]}")
        out[semantic] = values
    return out, _draco_indices(path, what, decoded, n_indices)


def _draco_indices(path: Path, what: str, decoded, n_indices: int | None) -> np.ndarray | None:
    """(3F,) uint32 triangle corners of a decoded Draco mesh, checked against the accessors."""
    faces = getattr(decoded, "faces", None)
    if n_indices is None:
        return None
    if faces is None:
        raise DriveFormatError(path, f"{what}: the Draco data is a point cloud but the primitive has indices")
    corners = np.asarray(faces, dtype=np.uint32).reshape(-1)
    if len(corners) != n_indices:
        raise DriveFormatError(path, f"{what}: Draco data has {len(corners)} indices, its accessor {n_indices}")
    n_points = len(decoded.points)
    if len(corners) and int(corners.max()) >= n_points:
        raise DriveFormatError(path, f"{what}: Draco indices reach vertex {int(corners.max())} of {n_points}")
    return corners

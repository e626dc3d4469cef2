"""A glTF 2.0 document (.gltf, .glb, .vrm) parsed by pygltflib, with its buffers and accessors.

GLB containers are recognised by their magic bytes whatever the extension (VRM files are GLB).
Buffers come from the GLB BIN chunk, `data:` URIs or files beside a .gltf. Accessors are read
with their byte stride, `normalized` integers and sparse substitution. Geometry compressed with
meshopt or Draco is refused with a hint on how to decompress it. Every problem raises
DriveFormatError naming the file.
"""

from __future__ import annotations

import base64
import binascii
import os
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from drive_core.errors import DriveFormatError

GLB_MAGIC = b"glTF"
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942

COMPONENT_DTYPES = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"), 5123: np.dtype("<u2"),
                    5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_LISTS = ("nodes", "meshes", "skins", "accessors", "bufferViews", "buffers", "scenes")

_MESHOPT_HINT = ("decompress it first (e.g. `gltfpack -i IN.glb -o OUT.glb -noq`, or gltf-transform's API with the "
                 "meshopt decoder, writing without the extension)")
_DRACO_HINT = "decompress it first (e.g. `gltf-transform copy IN.glb OUT.glb`, which decodes Draco)"
UNSUPPORTED_EXTENSIONS = {
    "EXT_meshopt_compression": _MESHOPT_HINT,
    "KHR_meshopt_compression": _MESHOPT_HINT,
    "KHR_draco_mesh_compression": _DRACO_HINT,
}

#: What malformed documents make Python, numpy and pygltflib raise; turned into DriveFormatError.
MALFORMED = (KeyError, IndexError, ValueError, TypeError, AttributeError, struct.error, OverflowError,
             UnicodeDecodeError, binascii.Error, np.linalg.LinAlgError, RecursionError)


def _check_glb(path: Path, data: bytes) -> None:
    """Check the GLB header and chunk table (pygltflib would silently read truncated chunks)."""
    if len(data) < 20:
        raise DriveFormatError(path, f"GLB file too short ({len(data)} bytes)")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != 2:
        raise DriveFormatError(path, f"GLB version {version} is not supported (only glTF 2.0)")
    if length > len(data):
        raise DriveFormatError(path, f"GLB header declares {length} bytes but the file has {len(data)} (truncated)")
    offset, kinds = 12, []
    while offset < length:
        if offset + 8 > length:
            raise DriveFormatError(path, f"GLB chunk header at byte {offset} is cut off")
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise DriveFormatError(path, f"GLB chunk at byte {offset} declares {size} bytes past the end (truncated)")
        kinds.append(kind)
        offset += 8 + size
    if not kinds or kinds[0] != CHUNK_JSON:
        raise DriveFormatError(path, "GLB file does not start with a JSON chunk")
    if kinds.count(CHUNK_JSON) != 1 or kinds.count(CHUNK_BIN) > 1:
        raise DriveFormatError(path, "GLB file must hold one JSON chunk and at most one BIN chunk")


def _parse(path: Path, data: bytes):
    import pygltflib

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pygltflib warns on unknown chunk types and versions
        if data[:4] == GLB_MAGIC:
            _check_glb(path, data)
            return pygltflib.GLTF2.load_from_bytes(data)
        return pygltflib.GLTF2.gltf_from_json(data.decode("utf-8"))


def _buffer_bytes(path: Path, gltf, index: int, buffer) -> bytes:
    uri = buffer.uri
    if uri is None:
        blob = gltf.binary_blob()
        if index != 0 or blob is None:
            raise DriveFormatError(path, f"buffer {index} has no uri and there is no GLB BIN chunk for it")
        data = bytes(blob)
    elif uri.startswith("data:"):
        head, sep, payload = uri.partition(",")
        if not sep or not head.endswith(";base64"):
            raise DriveFormatError(path, f"buffer {index}: only base64 data URIs are supported")
        data = base64.b64decode(payload, validate=True)
    else:
        source = path.parent / unquote(uri)
        try:
            data = source.read_bytes()
        except OSError as exc:
            raise DriveFormatError(path, f"buffer {index}: cannot read {source}: {exc.strerror or exc}") from None
    length = buffer.byteLength
    if not isinstance(length, int) or length < 0 or length > len(data):
        raise DriveFormatError(path, f"buffer {index} declares {length} bytes but holds {len(data)}")
    return data[:length]


def _check_extensions(path: Path, gltf) -> None:
    """Refuse compressed geometry whether it is required or only used (meshopt fallback buffers
    usually hold no data)."""
    for name in [*(gltf.extensionsRequired or []), *(gltf.extensionsUsed or [])]:
        if name in UNSUPPORTED_EXTENSIONS:
            raise DriveFormatError(path, f"{name} (compressed geometry) is not supported; "
                                         f"{UNSUPPORTED_EXTENSIONS[name]}")


@dataclass(frozen=True)
class GltfDocument:
    """path: the file; gltf: the pygltflib GLTF2 object; buffers: the bytes of each buffer."""

    path: Path
    gltf: object
    buffers: tuple[bytes, ...]

    def fail(self, problem: str) -> DriveFormatError:
        return DriveFormatError(self.path, problem)

    def item(self, items, index, what: str):
        """items[index], checking that `index` is an integer in range."""
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items or ()):
            raise self.fail(f"{what} refers to index {index!r}, outside 0..{len(items or ()) - 1}")
        return items[index]

    def _view_bytes(self, view_index, offset, count: int, element: int, what: str) -> np.ndarray:
        """(count, element) uint8 rows of bufferView `view_index` from byte `offset`."""
        view = self.item(self.gltf.bufferViews, view_index, f"{what}'s bufferView")
        data = self.item(self.buffers, view.buffer, f"bufferView {view_index}'s buffer")
        start, length = view.byteOffset or 0, view.byteLength
        stride = view.byteStride or element
        offset = offset or 0
        if not all(isinstance(v, int) and v >= 0 for v in (start, length, stride, offset)) or stride < element:
            raise self.fail(f"bufferView {view_index} has an invalid offset, length or stride")
        if start + length > len(data):
            raise self.fail(f"bufferView {view_index} runs past the end of its buffer")
        if count == 0:
            return np.zeros((0, element), dtype=np.uint8)
        if offset + stride * (count - 1) + element > length:
            raise self.fail(f"{what} ({count} elements) runs past the end of bufferView {view_index}")
        raw = np.frombuffer(data, dtype=np.uint8, count=length - offset, offset=start + offset)
        return np.lib.stride_tricks.as_strided(raw, shape=(count, element), strides=(stride, 1), writeable=False)

    def accessor(self, index, what: str) -> np.ndarray:
        """(count, components) array of accessor `index`: float64 for float and normalised
        accessors (integers scaled to [0, 1], or [-1, 1] when signed), int64 otherwise."""
        acc = self.item(self.gltf.accessors, index, what)
        what = f"{what} (accessor {index})"
        if acc.componentType not in COMPONENT_DTYPES or acc.type not in TYPE_COMPONENTS:
            raise self.fail(f"{what} has unsupported componentType {acc.componentType!r} / type {acc.type!r}")
        dtype, n = COMPONENT_DTYPES[acc.componentType], TYPE_COMPONENTS[acc.type]
        count = acc.count
        if not isinstance(count, int) or count < 0:
            raise self.fail(f"{what} has an invalid count {count!r}")
        if acc.bufferView is None:
            if acc.sparse is None or count > 64 * max(sum(len(b) for b in self.buffers), 1):
                raise self.fail(f"{what} has no bufferView and no sparse data")
            values = np.zeros((count, n), dtype=dtype)
        else:
            rows = self._view_bytes(acc.bufferView, acc.byteOffset, count, n * dtype.itemsize, what)
            values = rows.copy().view(dtype).reshape(count, n)
        if acc.sparse is not None:
            values = self._apply_sparse(acc.sparse, values, dtype, n, what)
        if acc.normalized and dtype.kind in "iu":
            top = float(np.iinfo(dtype).max)
            return np.maximum(values / top, -1.0)
        return values.astype(np.float64 if dtype.kind == "f" else np.int64)

    def _apply_sparse(self, sparse, values: np.ndarray, dtype: np.dtype, n: int, what: str) -> np.ndarray:
        count, idx, val = sparse.count, sparse.indices, sparse.values
        if not isinstance(count, int) or count < 1 or idx is None or val is None:
            raise self.fail(f"{what} has an invalid sparse block")
        itype = COMPONENT_DTYPES.get(idx.componentType)
        if itype is None or itype.kind != "u":
            raise self.fail(f"{what}: sparse indices must be unsigned integers")
        rows = self._view_bytes(idx.bufferView, idx.byteOffset, count, itype.itemsize, f"{what} sparse indices")
        where = rows.copy().view(itype).ravel().astype(np.int64)
        if where.max() >= len(values):
            raise self.fail(f"{what}: sparse index {where.max()} is out of range")
        rows = self._view_bytes(val.bufferView, val.byteOffset, count, n * dtype.itemsize, f"{what} sparse values")
        values = values.copy()
        values[where] = rows.copy().view(dtype).reshape(count, n)
        return values


def read_gltf(path: str | os.PathLike) -> GltfDocument:
    """Parse a .gltf/.glb/.vrm file and load its buffers; DriveFormatError on any problem."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DriveFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    try:
        gltf = _parse(path, data)
        if gltf is None or not all(isinstance(getattr(gltf, k), list) for k in _LISTS):
            raise DriveFormatError(path, "not a glTF 2.0 document (missing or malformed top-level arrays)")
        _check_extensions(path, gltf)
        buffers = tuple(_buffer_bytes(path, gltf, i, b) for i, b in enumerate(gltf.buffers or []))
    except DriveFormatError:
        raise
    except MALFORMED as exc:
        raise DriveFormatError(path, f"not a valid glTF file: {type(exc).__name__}: {exc}") from None
    return GltfDocument(path, gltf, buffers)

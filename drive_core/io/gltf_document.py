"""A glTF 2.0 document (.gltf, .glb, .vrm) parsed by pygltflib, with its buffers and accessors.

GLB containers are recognised by their magic bytes whatever the extension (VRM files are GLB).
Buffers come from the GLB BIN chunk, `data:` URIs or files beside a .gltf. Accessors are read
with their byte stride, `normalized` integers (KHR_mesh_quantization stores positions, normals,
texture coordinates and weights as integers) and sparse substitution. Compressed geometry is
decoded on first use by `drive_core.io.gltf_compression`: meshopt bufferViews (fallback buffers
are not loaded) and Draco primitives, whose decoded attributes stand in for their accessors.
A file that requires an extension changing the geometry that is not decoded here is refused.
Every problem raises DriveFormatError naming the file.
"""

from __future__ import annotations

import base64
import binascii
import os
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from drive_core.errors import DriveFormatError
from drive_core.files import read_file_bytes, read_referenced_file
from drive_core.io.gltf_compression import (DRACO_EXTENSION, MESHOPT_EXTENSIONS, decode_draco, decode_meshopt_view,
                                            draco_extension, is_fallback, meshopt_extension)

GLB_MAGIC = b"glTF"
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942

COMPONENT_DTYPES = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"), 5123: np.dtype("<u2"),
                    5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_LISTS = ("nodes", "meshes", "skins", "accessors", "bufferViews", "buffers", "scenes")

#: Required extensions that are read: decoded geometry, and extensions that leave the bind-pose
#: geometry and skin alone (materials, textures, lights, VRM data, the splat attributes).
DECODED_EXTENSIONS = (*MESHOPT_EXTENSIONS, DRACO_EXTENSION, "KHR_mesh_quantization")
HARMLESS_EXTENSION_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "MSFT_texture_", "KHR_lights_",
                               "EXT_lights_", "KHR_xmp", "KHR_animation_pointer", "VRM", "VRMC_",
                               "KHR_gaussian_splatting")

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


def _uses_meshopt(gltf) -> bool:
    return any(name in MESHOPT_EXTENSIONS for name in gltf.extensionsUsed or [])


#: The largest file an image uri may name (bytes); buffers are read up to their byteLength.
MAX_EXTERNAL_BYTES = 1 << 30


def read_reference(path: Path, uri: str, what: str, limit: int) -> bytes:
    """The bytes an external `uri` of the glTF file `path` names (a base64 data URI or a file),
    at most `limit` of them. A file must be a regular file inside the glTF file's own folder
    (no `..`, absolute or %-encoded escape, no device or pipe); a data URI is size-checked
    before it is decoded. Raises DriveFormatError naming `path` and `what` (e.g. "buffer 0")."""
    if uri.startswith("data:"):
        head, sep, payload = uri.partition(",")
        if not sep or not head.endswith(";base64"):
            raise DriveFormatError(path, f"{what}: only base64 data URIs are supported")
        if len(payload) > 4 * (limit // 3 + 1):
            raise DriveFormatError(path, f"{what}: the data URI holds more than the {limit} bytes declared")
        try:
            return base64.b64decode(payload, validate=True)
        except ValueError:
            raise DriveFormatError(path, f"{what}: the data URI is not valid base64") from None
    return read_referenced_file(path, unquote(uri), what, limit)


def _buffer_bytes(path: Path, gltf, index: int, buffer) -> bytes | None:
    """The bytes of a buffer, or None for a meshopt fallback or placeholder buffer (never read)."""
    uri = buffer.uri
    if is_fallback(buffer) or (uri is None and index != 0 and _uses_meshopt(gltf)):
        return None
    if uri is None:
        blob = gltf.binary_blob()
        if index != 0 or blob is None:
            raise DriveFormatError(path, f"buffer {index} has no uri and there is no GLB BIN chunk for it")
        data = bytes(blob)
    else:
        declared = buffer.byteLength
        limit = declared if isinstance(declared, int) and 0 <= declared <= MAX_EXTERNAL_BYTES else 0
        data = read_reference(path, str(uri), f"buffer {index}", limit)
    length = buffer.byteLength
    if not isinstance(length, int) or length < 0 or length > len(data):
        raise DriveFormatError(path, f"buffer {index} declares {length} bytes but holds {len(data)}")
    return data[:length]


def _check_extensions(path: Path, gltf) -> None:
    """Refuse a file that requires an extension which is neither decoded nor harmless."""
    required = gltf.extensionsRequired or []
    if not isinstance(required, list):
        raise DriveFormatError(path, "extensionsRequired must be a list")
    for name in required:
        if name not in DECODED_EXTENSIONS and not str(name).startswith(HARMLESS_EXTENSION_PREFIXES):
            raise DriveFormatError(path, f"the file requires extension {name}, which the importer does not support")


def _draco_owners(doc: "GltfDocument") -> dict[int, tuple[int, int, str | None]]:
    """accessor index -> (mesh, primitive, semantic or None for indices) for Draco primitives."""
    owners: dict[int, tuple[int, int, str | None]] = {}
    for m, mesh in enumerate(doc.gltf.meshes):
        for p, primitive in enumerate(mesh.primitives or []):
            ext = draco_extension(primitive)
            if ext is None:
                continue
            ids = ext.get("attributes") if isinstance(ext, dict) else None
            attrs = primitive.attributes if isinstance(primitive.attributes, dict) else vars(primitive.attributes)
            claims = [(attrs[k], k) for k in (ids or {}) if attrs.get(k) is not None]
            if primitive.indices is not None:
                claims.append((primitive.indices, None))
            for accessor, semantic in claims:
                if owners.setdefault(accessor, (m, p, semantic)) != (m, p, semantic):
                    raise doc.fail(f"accessor {accessor} is decoded by two Draco primitives")
    return owners


@dataclass(frozen=True)
class GltfDocument:
    """path: the file; gltf: the pygltflib GLTF2 object; buffers: the bytes of each buffer (None for a
    meshopt fallback buffer, which is never loaded). Compressed views and Draco primitives are
    decoded on first use and kept."""

    path: Path
    gltf: object
    buffers: tuple[bytes | None, ...]
    _decoded: dict = field(default_factory=dict, repr=False, compare=False)

    def fail(self, problem: str) -> DriveFormatError:
        return DriveFormatError(self.path, problem)

    def item(self, items, index, what: str):
        """items[index], checking that `index` is an integer in range."""
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items or ()):
            raise self.fail(f"{what} refers to index {index!r}, outside 0..{len(items or ()) - 1}")
        return items[index]

    def view_data(self, view_index, what: str) -> tuple[bytes, int, int, int | None]:
        """(bytes, start, length, byteStride) of bufferView `view_index`: its range of its buffer,
        or the whole of its decoded bytes when it is meshopt-compressed."""
        view = self.item(self.gltf.bufferViews, view_index, f"{what}'s bufferView")
        if meshopt_extension(view) is not None:
            key = ("view", view_index)
            if key not in self._decoded:
                self._decoded[key] = decode_meshopt_view(self.path, view_index, view, self.buffers)
            data = self._decoded[key]
            return data, 0, len(data), view.byteStride
        data = self.item(self.buffers, view.buffer, f"bufferView {view_index}'s buffer")
        if data is None:
            raise self.fail(f"bufferView {view_index} is not compressed but its buffer {view.buffer} is a meshopt "
                            "fallback buffer without data")
        start, length = view.byteOffset or 0, view.byteLength
        if not all(isinstance(v, int) and v >= 0 for v in (start, length)):
            raise self.fail(f"bufferView {view_index} has an invalid offset or length")
        if start + length > len(data):
            raise self.fail(f"bufferView {view_index} runs past the end of its buffer")
        return data, start, length, view.byteStride

    def _view_bytes(self, view_index, offset, count: int, element: int, what: str) -> np.ndarray:
        """(count, element) uint8 rows of bufferView `view_index` from byte `offset`."""
        data, start, length, stride = self.view_data(view_index, what)
        stride = stride or element
        offset = offset or 0
        if not all(isinstance(v, int) and v >= 0 for v in (stride, offset)) or stride < element:
            raise self.fail(f"bufferView {view_index} has an invalid offset, length or stride")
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
        if index in self._draco_owners:
            values = self._draco_accessor(index, count, dtype, n, what)
        elif acc.bufferView is None:
            if acc.sparse is None or count > 64 * max(sum(len(b or b"") for b in self.buffers), 1):
                raise self.fail(f"{what} has no bufferView and no sparse data")
            values = np.zeros((count, n), dtype=dtype)
        else:
            rows = self._view_bytes(acc.bufferView, acc.byteOffset, count, n * dtype.itemsize, what)
            values = rows.copy().view(dtype).reshape(count, n)
        if acc.sparse is not None:
            values = self._apply_sparse(acc.sparse, values, dtype, n, what)
        if acc.normalized and values.dtype.kind in "iu":
            top = float(np.iinfo(dtype).max)
            return np.maximum(values / top, -1.0)
        return values.astype(np.float64 if values.dtype.kind == "f" else np.int64)

    @property
    def _draco_owners(self) -> dict[int, tuple[int, int, str | None]]:
        if "draco owners" not in self._decoded:
            self._decoded["draco owners"] = _draco_owners(self)
        return self._decoded["draco owners"]

    def _draco_accessor(self, index: int, count: int, dtype: np.dtype, n: int, what: str) -> np.ndarray:
        """(count, n) values of an accessor that a Draco primitive decodes, integers as `dtype`."""
        m, p, semantic = self._draco_owners[index]
        attributes, indices = self._draco_primitive(m, p)
        values = indices.reshape(-1, 1) if semantic is None else attributes[semantic]
        if values.shape != (count, n):
            raise self.fail(f"{what}: Draco data has shape {values.shape}, the accessor needs ({count}, {n})")
        if values.dtype.kind == "f" or dtype.kind == "f":
            return values.astype(np.float64)
        if len(values) and (values.min() < np.iinfo(dtype).min or values.max() > np.iinfo(dtype).max):
            raise self.fail(f"{what}: Draco integers do not fit the accessor's {dtype.name} components")
        return values.astype(dtype)

    def _draco_primitive(self, m: int, p: int) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
        """Decoded ({semantic: values}, indices or None) of Draco primitive `p` of mesh `m`."""
        key = ("draco", m, p)
        if key not in self._decoded:
            primitive = self.gltf.meshes[m].primitives[p]
            what = f"mesh {m} primitive {p}"
            ext = draco_extension(primitive)
            if not isinstance(ext, dict):
                raise self.fail(f"{what}: {DRACO_EXTENSION} must be an object")
            data, start, length, _ = self.view_data(ext.get("bufferView"), f"{what} {DRACO_EXTENSION}")
            attrs = primitive.attributes if isinstance(primitive.attributes, dict) else vars(primitive.attributes)
            counts = {k: self.item(self.gltf.accessors, attrs[k], f"{what} {k}").count
                      for k in ext.get("attributes") or {} if attrs.get(k) is not None}
            n_indices = None if primitive.indices is None else self.item(
                self.gltf.accessors, primitive.indices, f"{what} indices").count
            self._decoded[key] = decode_draco(self.path, what, ext, data[start:start + length], counts, n_indices)
        return self._decoded[key]

    def _apply_sparse(self, sparse, values: np.ndarray, dtype: np.dtype, n: int, what: str) -> np.ndarray:
        count, idx, val = sparse.count, sparse.indices, sparse.values
        if not isinstance(count, int) or count < 1 or idx is None or val is None:
            raise self.fail(f"{what} has an invalid sparse block")
        if values.dtype != dtype:
            raise self.fail(f"{what}: sparse substitution into Draco-decoded {values.dtype.name} values")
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
    data = read_file_bytes(path)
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

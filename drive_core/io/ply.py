"""PLY files: a header parser and element reader shared by every PLY flavour, and the INRIA
3DGS layout (read and write).

INRIA layout: per vertex `x y z [nx ny nz] f_dc_0..2 f_rest_0..M-1
opacity scale_0..2 rot_0..3`, M in {0, 9, 24, 45} for SH degree 0-3, `f_rest` channel-major
(all red coefficients, then green, then blue). Any other vertex property (normals included) is
kept in `Gaussians.extras` and written back after the standard ones, normals in their usual
place, so read -> write -> read is lossless (extras become float32 on write).

Readers raise `DriveFormatError(path, problem)` for every malformed input and nothing else.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from numpy.lib import recfunctions

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.atomic import write_atomic
from drive_core.files import read_file_bytes

#: PLY scalar type names -> numpy type codes (without byte order).
PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_HEADER_LIMIT = 1 << 20  # bytes searched for end_header
_END_HEADER = re.compile(rb"(?:^|\n)end_header[ \t\r]*(?:\n|\Z)")

REQUIRED = ("x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
            "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3")
NORMALS = ("nx", "ny", "nz")
_REST = re.compile(r"f_rest_(\d+)\Z")
_REST_COUNTS = {0: 1, 9: 4, 24: 9, 45: 16}  # f_rest properties -> SH coefficients per channel


# ----------------------------------------------------------------------------- header
@dataclass(frozen=True)
class PlyProperty:
    """One property: numpy type code `type` ('f4', 'u1', ...); `count_type` is set for lists."""

    name: str
    type: str
    count_type: str | None = None


@dataclass(frozen=True)
class PlyElement:
    name: str
    count: int
    properties: tuple[PlyProperty, ...]

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.properties]

    @property
    def has_lists(self) -> bool:
        return any(p.count_type is not None for p in self.properties)


@dataclass(frozen=True)
class PlyHeader:
    """format: 'ascii', 'binary_little_endian' or 'binary_big_endian'; data_start: byte offset
    of the first element's data."""

    format: str
    elements: tuple[PlyElement, ...]
    data_start: int

    def element(self, name: str) -> PlyElement | None:
        return next((e for e in self.elements if e.name == name), None)


def _ply_type(token: str, path, lineno: int) -> str:
    if token not in PLY_TYPES:
        raise DriveFormatError(path, f"header line {lineno}: unknown property type {token!r}")
    return PLY_TYPES[token]


def read_ply_header(data: bytes, path: str | os.PathLike | None) -> PlyHeader:
    """Parse and validate the header at the start of `data`."""
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise DriveFormatError(path, "not a PLY file (it does not start with the line 'ply')")
    match = _END_HEADER.search(data, 0, _HEADER_LIMIT)
    if match is None:
        raise DriveFormatError(path, "malformed PLY header: no 'end_header' line (truncated?)")
    lines = data[: match.start()].decode("latin-1").split("\n")
    fmt = None
    elements: list[tuple[str, int, list[PlyProperty]]] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "format":
            if fmt is not None or elements or len(words) != 3:
                raise DriveFormatError(path, f"header line {lineno}: malformed format line {raw.strip()!r}")
            if words[1] not in FORMATS:
                raise DriveFormatError(path, f"unsupported PLY format {words[1]!r} (expected ascii, "
                                       "binary_little_endian or binary_big_endian)")
            if words[2] not in ("1.0", "1"):
                raise DriveFormatError(path, f"unsupported PLY version {words[2]!r}")
            fmt = words[1]
        elif key == "element":
            if len(words) != 3 or not re.fullmatch(r"[0-9]+", words[2]):
                raise DriveFormatError(path, f"header line {lineno}: malformed element line {raw.strip()!r}")
            if any(words[1] == e[0] for e in elements):
                raise DriveFormatError(path, f"header line {lineno}: element {words[1]!r} declared twice")
            elements.append((words[1], int(words[2]), []))
        elif key == "property":
            if not elements:
                raise DriveFormatError(path, f"header line {lineno}: property before any element")
            if len(words) == 3 and words[1] != "list":
                prop = PlyProperty(words[2], _ply_type(words[1], path, lineno))
            elif len(words) == 5 and words[1] == "list":
                count_type = _ply_type(words[2], path, lineno)
                if count_type[0] == "f":
                    raise DriveFormatError(path, f"header line {lineno}: list count type must be an integer")
                prop = PlyProperty(words[4], _ply_type(words[3], path, lineno), count_type)
            else:
                raise DriveFormatError(path, f"header line {lineno}: malformed property line {raw.strip()!r}")
            props = elements[-1][2]
            if any(p.name == prop.name for p in props):
                raise DriveFormatError(path, f"header line {lineno}: property {prop.name!r} declared twice "
                                       f"in element {elements[-1][0]!r}")
            props.append(prop)
        else:
            raise DriveFormatError(path, f"header line {lineno}: unknown keyword {key!r}")
    if fmt is None:
        raise DriveFormatError(path, "malformed PLY header: no 'format' line")
    return PlyHeader(
        format=fmt,
        elements=tuple(PlyElement(n, c, tuple(p)) for n, c, p in elements),
        data_start=match.end(),
    )


# ----------------------------------------------------------------------------- element data
def read_ply_elements(data: bytes, header: PlyHeader, path) -> dict[str, np.ndarray | None]:
    """Every element's rows as a structured array with one field per property (None for
    elements with list properties or no properties, whose bytes are checked and skipped).

    Binary data keeps the declared types; ASCII data is float64 (exact for every PLY type).
    Counts are checked against the data before anything is allocated, and data left over
    after the last element is an error (the header's counts do not match the file).
    """
    if header.format == "ascii":
        return _read_ascii(data, header, path)
    order = FORMATS[header.format]
    out: dict[str, np.ndarray | None] = {}
    offset = header.data_start
    for el in header.elements:
        if el.has_lists:
            offset = _skip_binary_lists(data, offset, el, order, path)
            out[el.name] = None
            continue
        dtype = np.dtype([(p.name, order + p.type) for p in el.properties])
        size = el.count * dtype.itemsize
        if offset + size > len(data):
            raise DriveFormatError(path, f"truncated: element {el.name!r} declares {el.count} rows "
                                   f"({size} bytes) but only {len(data) - offset} bytes remain")
        out[el.name] = np.frombuffer(data, dtype, el.count, offset) if dtype.itemsize else None
        offset += size
    if offset != len(data):
        raise DriveFormatError(path, f"{len(data) - offset} bytes after the last element: "
                               "the element counts in the header do not match the data")
    return out


def _nbytes(code: str) -> int:
    """Size of a numpy type code such as 'f4'."""
    return int(code[1:])


def _skip_binary_lists(data: bytes, offset: int, el: PlyElement, order: str, path) -> int:
    """Offset just past element `el`, whose rows hold list properties."""
    byteorder = "little" if order == "<" else "big"

    def row_at(pos: int) -> tuple[int, list[int]]:
        """(end offset, list lengths) of the row starting at `pos`."""
        lengths = []
        for p in el.properties:
            if p.count_type is None:
                pos += _nbytes(p.type)
                continue
            csize = _nbytes(p.count_type)
            if pos + csize > len(data):
                raise DriveFormatError(path, f"truncated: element {el.name!r} (list data) ends past the end of file")
            n = int.from_bytes(data[pos:pos + csize], byteorder, signed=p.count_type[0] == "i")
            if n < 0:
                raise DriveFormatError(path, f"element {el.name!r}: negative list length {n}")
            lengths.append(n)
            pos += csize + n * _nbytes(p.type)
        return pos, lengths

    smallest_row = sum(_nbytes(p.type if p.count_type is None else p.count_type) for p in el.properties)
    if offset + el.count * smallest_row > len(data):
        raise DriveFormatError(path, f"truncated: element {el.name!r} declares {el.count} rows of at least "
                               f"{smallest_row} bytes but only {len(data) - offset} bytes remain")
    if el.count == 0:
        return offset
    end, first = row_at(offset)
    row = end - offset
    # Fast path: every row has the first row's list lengths (triangle meshes, fixed strips).
    if offset + el.count * row <= len(data):
        fields, pos, it = [], 0, iter(first)
        for i, p in enumerate(el.properties):
            if p.count_type is not None:
                fields.append((f"c{i}", order + p.count_type, pos))
                pos += _nbytes(p.count_type) + next(it) * _nbytes(p.type)
            else:
                pos += _nbytes(p.type)
        counts = np.frombuffer(data, np.dtype({
            "names": [f[0] for f in fields], "formats": [f[1] for f in fields],
            "offsets": [f[2] for f in fields], "itemsize": row,
        }), el.count, offset)
        if all(np.all(counts[name] == n) for (name, _, _), n in zip(fields, first)):
            return offset + el.count * row
    # Slow path: walk row by row (bounded by the file size: each row has at least one count).
    for _ in range(el.count):
        offset = row_at(offset)[0]
    if offset > len(data):
        raise DriveFormatError(path, f"truncated: element {el.name!r} (list data) ends past the end of file")
    return offset


def _read_ascii(data: bytes, header: PlyHeader, path) -> dict[str, np.ndarray | None]:
    tokens = data[header.data_start:].split()
    out: dict[str, np.ndarray | None] = {}
    pos = 0

    def numbers(lo: int, hi: int, what: str) -> np.ndarray:
        try:
            return np.array(tokens[lo:hi], dtype=np.bytes_).astype(np.float64)
        except ValueError:
            raise DriveFormatError(path, f"element {what!r}: a value is not a number") from None

    for el in header.elements:
        k = len(el.properties)
        need = el.count * k  # exact without lists, a lower bound with them
        if pos + need > len(tokens):
            raise DriveFormatError(path, f"truncated: element {el.name!r} declares {el.count} rows "
                                   f"(at least {need} values) but only {len(tokens) - pos} values remain")
        if not el.has_lists:
            if k:
                vals = numbers(pos, pos + need, el.name).reshape(el.count, k)
                dtype = np.dtype([(p.name, "f8") for p in el.properties])
                out[el.name] = recfunctions.unstructured_to_structured(vals, dtype)
            else:
                out[el.name] = None
            pos += need
            continue
        for _ in range(el.count):
            for p in el.properties:
                if pos >= len(tokens):
                    raise DriveFormatError(path, f"truncated: element {el.name!r} ends past the end of file")
                if p.count_type is None:
                    pos += 1
                    continue
                if not tokens[pos].isdigit():
                    raise DriveFormatError(path, f"element {el.name!r}: bad list length {tokens[pos]!r}")
                pos += 1 + int(tokens[pos])
            if pos > len(tokens):
                raise DriveFormatError(path, f"truncated: element {el.name!r} ends past the end of file")
        out[el.name] = None
    if pos != len(tokens):
        raise DriveFormatError(path, f"{len(tokens) - pos} values after the last element: "
                               "the element counts in the header do not match the data")
    return out


# ----------------------------------------------------------------------------- INRIA layout
def read_ply(path: str | os.PathLike) -> Gaussians:
    """Read an INRIA 3DGS PLY (binary either endianness, or ASCII)."""
    data = read_file_bytes(path)
    return decode_inria_ply(data, read_ply_header(data, path), path)


def decode_inria_ply(data: bytes, header: PlyHeader, path) -> Gaussians:
    """Gaussians from PLY `data` whose parsed header is `header`."""
    vertex = header.element("vertex")
    if vertex is None:
        raise DriveFormatError(path, "the PLY has no 'vertex' element")
    if vertex.has_lists:
        raise DriveFormatError(path, "the 'vertex' element has list properties; not a 3DGS file")
    names = vertex.names
    missing = [name for name in REQUIRED if name not in names]
    if missing:
        raise DriveFormatError(path, f"the 'vertex' element lacks required 3DGS properties: {', '.join(missing)}")
    rest = sorted(int(m.group(1)) for m in map(_REST.match, names) if m)
    if rest != list(range(len(rest))) or len(rest) not in _REST_COUNTS:
        raise DriveFormatError(path, "f_rest properties must be f_rest_0..f_rest_(M-1) with M = 9, 24 "
                               f"or 45 (SH degree 1-3); found {len(rest)} of them")
    rows = read_ply_elements(data, header, path)["vertex"]
    if vertex.count == 0:
        raise DriveFormatError(path, "no splats: the vertex element has 0 rows")
    with np.errstate(over="ignore", invalid="ignore"):  # doubles beyond float32 become inf, caught below
        cols = {name: np.asarray(rows[name], dtype=np.float32) for name in names}
    bad = [name for name in names if not np.all(np.isfinite(cols[name]))]
    if bad:
        raise DriveFormatError(path, f"NaN or infinite values in properties: {', '.join(bad)}")
    n, k = vertex.count, _REST_COUNTS[len(rest)]
    sh = np.empty((n, k, 3), dtype=np.float32)
    for c in range(3):
        sh[:, 0, c] = cols[f"f_dc_{c}"]
        for j in range(k - 1):
            sh[:, 1 + j, c] = cols[f"f_rest_{c * (k - 1) + j}"]
    standard = set(REQUIRED) | {f"f_rest_{i}" for i in rest}
    return Gaussians(
        means=np.stack([cols["x"], cols["y"], cols["z"]], axis=1),
        log_scales=np.stack([cols[f"scale_{i}"] for i in range(3)], axis=1),
        quats=np.stack([cols[f"rot_{i}"] for i in range(4)], axis=1),
        opacity_logits=cols["opacity"],
        sh=sh,
        extras={name: cols[name] for name in names if name not in standard},
    )


def check_writable(g: Gaussians) -> None:
    if len(g) == 0:
        raise DriveValueError("cannot save an empty Gaussian set (readers reject files with no splats)")
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        if not np.all(np.isfinite(getattr(g, name))):
            raise DriveValueError(f"cannot save Gaussians with NaN or infinite {name}")
    for name, value in g.extras.items():
        if not np.all(np.isfinite(value)):
            raise DriveValueError(f"cannot save Gaussians with NaN or infinite extras[{name!r}]")


def inria_columns(g: Gaussians) -> list[tuple[str, np.ndarray]]:
    """The INRIA property columns (name, (N,) float32) of `g`, in file order."""
    k = g.sh.shape[1]
    extras = dict(g.extras)
    normals = [(n, extras.pop(n)) for n in NORMALS] if all(n in extras for n in NORMALS) else []
    cols = [(a, g.means[:, i]) for i, a in enumerate("xyz")] + normals
    cols += [(f"f_dc_{c}", g.sh[:, 0, c]) for c in range(3)]
    cols += [(f"f_rest_{c * (k - 1) + j}", g.sh[:, 1 + j, c]) for c in range(3) for j in range(k - 1)]
    cols += [("opacity", g.opacity_logits)]
    cols += [(f"scale_{i}", g.log_scales[:, i]) for i in range(3)]
    cols += [(f"rot_{i}", g.quats[:, i]) for i in range(4)]
    taken = {name for name, _ in cols}
    for name, value in extras.items():
        if name in taken or _REST.match(name) or not re.fullmatch(r"[!-~]+", name):
            raise DriveValueError(f"extras name {name!r} cannot be written as a PLY property")
        cols.append((name, value))
    return cols


def write_ply(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` as a binary little-endian INRIA PLY (float32 properties), atomically."""
    check_writable(g)
    cols = inria_columns(g)
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(g)}"]
    head += [f"property float {name}" for name, _ in cols] + ["end_header", ""]
    body = np.stack([v for _, v in cols], axis=1).astype("<f4")
    write_atomic(path, ["\n".join(head).encode("ascii"), body.tobytes()])

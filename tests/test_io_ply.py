"""INRIA 3DGS PLY: exact round trips, header variants, and every bad-input case."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians, read_ply, save_gaussians, write_ply
from drive_core.io.ply import write_atomic

SPLATS = Path(__file__).resolve().parents[2] / "shared" / "data" / "splats"
INRIA_ORDER = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]


def random_gaussians(n: int = 50, degree: int = 3, normals: bool = True, extras: tuple[str, ...] = (),
                     seed: int = 0) -> Gaussians:
    """Random finite Gaussians; `normals` adds nx/ny/nz extras, `extras` adds named ones."""
    rng = np.random.default_rng(seed)
    ex = {}
    if normals:
        ex.update(nx=rng.normal(size=n), ny=rng.normal(size=n), nz=rng.normal(size=n))
    ex.update({name: rng.normal(size=n) for name in extras})
    return Gaussians(
        means=rng.normal(size=(n, 3)),
        log_scales=rng.uniform(-6, 0, size=(n, 3)),
        quats=rng.normal(size=(n, 4)),
        opacity_logits=rng.normal(scale=3, size=n),
        sh=rng.normal(scale=0.5, size=(n, (degree + 1) ** 2, 3)),
        extras=ex,
    )


def assert_same(a: Gaussians, b: Gaussians) -> None:
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert list(a.extras) == list(b.extras)
    for key in a.extras:
        np.testing.assert_array_equal(a.extras[key], b.extras[key], err_msg=key)


def header_of(path: Path) -> list[str]:
    data = path.read_bytes()
    return data[: data.index(b"end_header")].decode().split("\n")


def properties_of(path: Path) -> list[str]:
    return [line.split()[-1] for line in header_of(path) if line.startswith("property")]


def ply_bytes(props: list[tuple[str, str]], rows: np.ndarray, fmt: str = "binary_little_endian",
              extra_header: str = "", tail: bytes = b"", count: int | None = None) -> bytes:
    """A one-element PLY: props [(type, name)], rows (N, P) float64 values."""
    n = len(rows) if count is None else count
    head = f"ply\nformat {fmt} 1.0\nelement vertex {n}\n"
    head += "".join(f"property {t} {name}\n" for t, name in props) + extra_header + "end_header\n"
    if fmt == "ascii":
        body = "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows).encode()
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        codes = {"float": "f4", "double": "f8", "uchar": "u1", "int": "i4", "short": "i2", "uint": "u4"}
        dtype = np.dtype([(name, order + codes[t]) for t, name in props])
        arr = np.zeros(len(rows), dtype)
        for j, (_, name) in enumerate(props):
            arr[name] = rows[:, j]
        body = arr.tobytes()
    return head.encode() + body + tail


MINIMAL = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
           "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]


def minimal_rows(n: int = 4) -> np.ndarray:
    return np.random.default_rng(1).integers(0, 5, size=(n, len(MINIMAL))).astype(np.float64)


def bad(tmp_path: Path, data: bytes, name: str = "bad_input.ply") -> str:
    """Write `data`, read it, and return the DriveFormatError message (which names the file)."""
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DriveFormatError) as info:
        read_ply(path)
    assert name in str(info.value)
    return str(info.value)


# ----------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("degree", [0, 1, 2, 3])
@pytest.mark.parametrize("normals", [True, False])
def test_round_trip_is_exact(tmp_path, degree, normals):
    g = random_gaussians(degree=degree, normals=normals)
    write_ply(tmp_path / "g.ply", g)
    back = read_ply(tmp_path / "g.ply")
    assert back.sh_degree == degree
    assert_same(g, back)
    n_rest = 3 * ((degree + 1) ** 2 - 1)
    expected = (INRIA_ORDER if normals else [p for p in INRIA_ORDER if p[0] != "n"])
    expected = expected + [f"f_rest_{i}" for i in range(n_rest)] + ["opacity", "scale_0", "scale_1", "scale_2",
                                                                     "rot_0", "rot_1", "rot_2", "rot_3"]
    assert properties_of(tmp_path / "g.ply") == expected


def test_extra_properties_round_trip_in_order(tmp_path):
    g = random_gaussians(degree=1, extras=("segment", "red", "confidence"))
    save_gaussians(tmp_path / "g.ply", g)
    back = load_gaussians(tmp_path / "g.ply")
    assert_same(g, back)
    assert properties_of(tmp_path / "g.ply")[-3:] == ["segment", "red", "confidence"]
    # write -> read -> write gives the same bytes
    save_gaussians(tmp_path / "again.ply", back)
    assert (tmp_path / "again.ply").read_bytes() == (tmp_path / "g.ply").read_bytes()


def test_f_rest_is_channel_major(tmp_path):
    g = random_gaussians(n=3, degree=1, normals=False)
    write_ply(tmp_path / "g.ply", g)
    rows = np.frombuffer((tmp_path / "g.ply").read_bytes()[-3 * 23 * 4:], "<f4").reshape(3, 23)
    props = properties_of(tmp_path / "g.ply")
    rest = rows[:, props.index("f_rest_0"):props.index("f_rest_0") + 9]
    np.testing.assert_array_equal(rest[:, 0:3], g.sh[:, 1:, 0])  # all red first
    np.testing.assert_array_equal(rest[:, 3:6], g.sh[:, 1:, 1])
    np.testing.assert_array_equal(rest[:, 6:9], g.sh[:, 1:, 2])


def test_big_endian_and_ascii_read_the_same_values(tmp_path):
    rows = minimal_rows()
    props = [("float", p) for p in MINIMAL]
    results = []
    for fmt in ("binary_little_endian", "binary_big_endian", "ascii"):
        (tmp_path / f"{fmt}.ply").write_bytes(ply_bytes(props, rows, fmt))
        results.append(read_ply(tmp_path / f"{fmt}.ply"))
    for r in results[1:]:
        assert_same(results[0], r)
    np.testing.assert_array_equal(results[0].means, rows[:, :3])


def test_ascii_with_crlf_and_comments(tmp_path):
    text = ply_bytes([("float", p) for p in MINIMAL], minimal_rows(2), "ascii",
                     extra_header="comment made by hand\nobj_info x\n").replace(b"\n", b"\r\n")
    (tmp_path / "crlf.ply").write_bytes(text)
    assert len(read_ply(tmp_path / "crlf.ply")) == 2


def test_property_types_are_cast_to_float32(tmp_path):
    props = [("double", "x"), ("int", "y"), ("short", "z")] + [("float", p) for p in MINIMAL[3:]]
    props += [("uchar", "red"), ("uint", "label")]
    rows = np.concatenate([minimal_rows(), [[255, 7]] * 4], axis=1)
    (tmp_path / "types.ply").write_bytes(ply_bytes(props, rows))
    g = read_ply(tmp_path / "types.ply")
    np.testing.assert_array_equal(g.means, rows[:, :3].astype(np.float32))
    assert g.extras["red"].dtype == np.float32 and np.all(g.extras["red"] == 255)
    assert list(g.extras) == ["red", "label"]


def test_elements_before_and_after_vertex_are_skipped(tmp_path):
    rows = minimal_rows()
    head = b"ply\nformat binary_little_endian 1.0\nelement camera 2\nproperty double fx\nproperty uchar id\n"
    head += b"element vertex 4\n" + b"".join(f"property float {p}\n".encode() for p in MINIMAL)
    head += b"element face 3\nproperty list uchar int vertex_indices\n"
    head += b"element edge 1\nproperty int a\nproperty int b\nend_header\n"
    camera = np.zeros(2, np.dtype([("fx", "<f8"), ("id", "u1")])).tobytes()
    vertex = rows.astype("<f4").tobytes()
    uniform_faces = b"".join(bytes([3]) + np.array([0, 1, 2], "<i4").tobytes() for _ in range(3))
    ragged_faces = bytes([3]) + np.arange(3, dtype="<i4").tobytes() + bytes([4]) + np.arange(4, dtype="<i4").tobytes()
    ragged_faces += bytes([0])
    edge = np.array([0, 1], "<i4").tobytes()
    for faces in (uniform_faces, ragged_faces):
        (tmp_path / "elements.ply").write_bytes(head + camera + vertex + faces + edge)
        np.testing.assert_array_equal(read_ply(tmp_path / "elements.ply").means, rows[:, :3])
    msg = bad(tmp_path, head + camera + vertex + ragged_faces[:-3] + edge)
    assert "face" in msg or "truncated" in msg


def test_ascii_list_elements_are_skipped(tmp_path):
    data = ply_bytes([("float", p) for p in MINIMAL], minimal_rows(2), "ascii",
                     extra_header="element face 2\nproperty list uchar int vertex_indices\n")
    data += b"3 0 1 1\n4 0 1 1 0\n"
    (tmp_path / "a.ply").write_bytes(data)
    assert len(read_ply(tmp_path / "a.ply")) == 2
    assert "truncated" in bad(tmp_path, data[:-4])


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path):
    target = tmp_path / "g.ply"
    write_ply(target, random_gaussians(n=5))
    before = target.read_bytes()

    def failing():
        yield b"partial"
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        write_atomic(target, failing())
    assert target.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["g.ply"]
    write_ply(target, random_gaussians(n=7))
    assert len(read_ply(target)) == 7 and sorted(os.listdir(tmp_path)) == ["g.ply"]


def test_save_rejects_empty_or_non_finite(tmp_path):
    g = random_gaussians(n=3)
    with pytest.raises(DriveValueError):
        write_ply(tmp_path / "e.ply", g.subset(np.zeros(3, bool)))
    with pytest.raises(DriveValueError):
        write_ply(tmp_path / "n.ply", g.replace(means=np.full((3, 3), np.nan)))
    with pytest.raises(DriveValueError):
        write_ply(tmp_path / "x.ply", g.replace(extras={"x": np.zeros(3)}))
    with pytest.raises(DriveValueError):
        write_ply(tmp_path / "s.ply", g.replace(extras={"has space": np.zeros(3)}))
    with pytest.raises(DriveValueError):
        write_ply(tmp_path / "r.ply", g.replace(extras={"f_rest_50": np.zeros(3)}))


# ----------------------------------------------------------------------------- bad input
def valid_bytes() -> bytes:
    return ply_bytes([("float", p) for p in MINIMAL], minimal_rows(4))


def test_truncated_body(tmp_path):
    assert "truncated" in bad(tmp_path, valid_bytes()[:-5])


def test_wrong_element_counts(tmp_path):
    props = [("float", p) for p in MINIMAL]
    assert "truncated" in bad(tmp_path, ply_bytes(props, minimal_rows(4), count=5))
    assert "do not match" in bad(tmp_path, ply_bytes(props, minimal_rows(4), count=3))


def test_absurd_count_is_rejected_before_allocating(tmp_path):
    msg = bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], minimal_rows(4), count=10**12))
    assert "1000000000000" in msg
    msg = bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], minimal_rows(4), "ascii", count=10**12))
    assert "truncated" in msg


def test_absurd_list_element_count_is_rejected_quickly(tmp_path):
    faces = b"element face 1000000000000\nproperty list uchar int vertex_indices\n"
    assert "truncated" in bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], minimal_rows(4),
                                                  extra_header=faces.decode(), tail=b"\x03" + bytes(12)))
    assert "truncated" in bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], minimal_rows(4), "ascii",
                                                  extra_header=faces.decode(), tail=b"3 0 1 2\n"))


def test_missing_properties_are_named(tmp_path):
    props = [("float", p) for p in MINIMAL if p not in ("opacity", "rot_3")]
    msg = bad(tmp_path, ply_bytes(props, minimal_rows(4)[:, :12]))
    assert "opacity" in msg and "rot_3" in msg and "x," not in msg


def test_point_cloud_without_faces_names_missing_properties(tmp_path):
    data = ply_bytes([("float", "x"), ("float", "y"), ("float", "z")], np.zeros((3, 3)))
    (tmp_path / "cloud.ply").write_bytes(data)
    with pytest.raises(DriveFormatError, match="cloud.ply.*f_dc_0"):
        load_gaussians(tmp_path / "cloud.ply")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_values(tmp_path, value):
    rows = minimal_rows()
    rows[2, MINIMAL.index("scale_1")] = value
    assert "scale_1" in bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], rows))


def test_double_overflowing_float32_is_non_finite(tmp_path):
    rows = minimal_rows()
    rows[0, 0] = 1e300
    props = [("double", "x")] + [("float", p) for p in MINIMAL[1:]]
    assert "x" in bad(tmp_path, ply_bytes(props, rows))


def test_zero_splats(tmp_path):
    assert "no splats" in bad(tmp_path, ply_bytes([("float", p) for p in MINIMAL], np.zeros((0, 14))))


@pytest.mark.parametrize("data, words", [
    (b"", "not a PLY"),
    (b"PLY\nformat ascii 1.0\nend_header\n", "not a PLY"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n", "end_header"),
    (b"ply\nelement vertex 1\nproperty float x\nend_header\n", "format"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex -1\nend_header\n", "element"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex\nend_header\n", "element"),
    (b"ply\nformat binary_little_endian 1.0\nproperty float x\nend_header\n", "before any element"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty half x\nend_header\n", "half"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float\nend_header\n", "property"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float x\n"
     b"end_header\n", "twice"),
    (b"ply\nformat binary_little_endian 1.0\nelement v 1\nelement v 1\nend_header\n", "twice"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nbogus line\nend_header\n", "bogus"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty list float int x\nend_header\n", "count"),
    (b"ply\nformat binary_little_endian 2.0\nend_header\n", "version"),
    (b"ply\nformat binary_little_endian 1.0\nend_header\n", "no 'vertex'"),
])
def test_malformed_headers(tmp_path, data, words):
    assert words in bad(tmp_path, data)


@pytest.mark.parametrize("fmt", ["binary_middle_endian", "text", "BINARY_LITTLE_ENDIAN"])
def test_unsupported_format_strings(tmp_path, fmt):
    data = valid_bytes().replace(b"binary_little_endian", fmt.encode(), 1)
    assert "unsupported PLY format" in bad(tmp_path, data)


def test_ascii_garbage_values(tmp_path):
    data = ply_bytes([("float", p) for p in MINIMAL], minimal_rows(2), "ascii")
    head, body = data.split(b"end_header\n")
    data = head + b"end_header\n" + body.replace(b"1.0", b"one", 1)
    assert "not a number" in bad(tmp_path, data)


def test_bad_f_rest_count_and_vertex_lists(tmp_path):
    props = [("float", p) for p in MINIMAL] + [("float", f"f_rest_{i}") for i in range(5)]
    assert "f_rest" in bad(tmp_path, ply_bytes(props, np.zeros((2, 19))))
    data = valid_bytes().replace(b"property float rot_3\n", b"property float rot_3\nproperty list uchar int ids\n")
    assert "list" in bad(tmp_path, data)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(DriveFormatError, match="nowhere.ply"):
        read_ply(tmp_path / "nowhere.ply")
    (tmp_path / "dir.ply").mkdir()
    with pytest.raises(DriveFormatError, match="dir.ply"):
        load_gaussians(tmp_path / "dir.ply")


def test_unknown_extension_and_option(tmp_path):
    (tmp_path / "thing.xyz").write_bytes(b"1 2 3\n")
    with pytest.raises(DriveFormatError, match="thing.xyz"):
        load_gaussians(tmp_path / "thing.xyz")
    with pytest.raises(DriveFormatError, match="out.obj"):
        save_gaussians(tmp_path / "out.obj", random_gaussians(n=2))
    with pytest.raises(DriveValueError, match="colour"):
        load_gaussians(tmp_path / "thing.ply", colour=1)


# ----------------------------------------------------------------------------- real files
REAL = {
    "loadersgl_train-1000.ply": (1000, 3, True),
    "gshairlod_donut_fused.ply": (45624, 0, False),
    "gs3d_lod4_tile_0.ply": (489, 3, True),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_files(tmp_path, name):
    path = SPLATS / name
    if not path.exists():
        pytest.skip(f"{path} not present")
    count, degree, normals = REAL[name]
    g = load_gaussians(path)
    assert len(g) == count and g.sh_degree == degree
    assert (list(g.extras) == ["nx", "ny", "nz"]) == normals
    for name_ in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        assert np.all(np.isfinite(getattr(g, name_)))
    save_gaussians(tmp_path / "copy.ply", g)
    assert_same(g, load_gaussians(tmp_path / "copy.ply"))
    assert properties_of(tmp_path / "copy.ply") == properties_of(path)
    # the file was already float32 little-endian INRIA: the copy is byte-identical after the header
    original, copy = path.read_bytes(), (tmp_path / "copy.ply").read_bytes()
    assert original[original.index(b"end_header\n") + 11:] == copy[copy.index(b"end_header\n") + 11:]

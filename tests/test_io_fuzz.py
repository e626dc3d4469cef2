"""Property tests: random bytes and mutated valid files make every reader either return
Gaussians or raise a DriveError (a DriveFormatError naming the file); nothing else escapes."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.io.compressed_ply import encode_compressed_ply
from drive_core.errors import DriveError, DriveFormatError
from drive_core.gaussians import Gaussians
from drive_core.io import load_gaussians, mesh_to_gaussians, read_compressed_ply, read_ply, read_splat, write_ply
from test_io_mesh import textured_quad
from test_io_ply import random_gaussians

FAST = settings(max_examples=500, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SLOW = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def check(reader, path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        result = reader(path)
    except DriveFormatError as exc:
        assert path.name in str(exc)
        return
    except DriveError:
        return
    assert isinstance(result, Gaussians)
    assert len(result) > 0


def mesh_reader(path: Path) -> Gaussians:
    return mesh_to_gaussians(path, n_splats=64).gaussians


# ----------------------------------------------------------------------------- valid seeds
def inria_bytes(fmt: str = "binary_little_endian") -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        write_ply(Path(tmp) / "seed.ply", random_gaussians(n=4, degree=1, extras=("label",)))
        data = (Path(tmp) / "seed.ply").read_bytes()
    if fmt == "binary_little_endian":
        return data
    head, body = data.split(b"end_header\n")
    rows = np.frombuffer(body, "<f4").reshape(4, -1)
    head = head.replace(b"binary_little_endian", fmt.encode())
    if fmt == "ascii":
        return head + b"end_header\n" + b"".join(b" ".join(b"%r" % float(v) for v in r) + b"\n" for r in rows)
    return head + b"end_header\n" + rows.astype(">f4").tobytes()


def with_faces(data: bytes) -> bytes:
    head, body = data.split(b"end_header\n")
    faces = b"".join(bytes([3]) + np.array([0, 1, 2], "<i4").tobytes() for _ in range(2))
    return head + b"element face 2\nproperty list uchar int vertex_indices\nend_header\n" + body + faces


SEEDS = {
    "le.ply": inria_bytes(),
    "be.ply": inria_bytes("binary_big_endian"),
    "ascii.ply": inria_bytes("ascii"),
    "faces.ply": with_faces(inria_bytes()),
    "compressed.ply": encode_compressed_ply(random_gaussians(n=10, degree=1, normals=False)),
}


def splat_seed() -> bytes:
    rows = np.zeros(6, np.dtype([("p", "<f4", 3), ("s", "<f4", 3), ("c", "u1", 4), ("r", "u1", 4)]))
    rows["s"], rows["c"], rows["r"] = 0.1, 200, 128
    return rows.tobytes()


def mesh_seeds() -> dict[str, bytes]:
    out = {}
    box = trimesh.creation.box()
    for ext in ("obj", "stl", "off", "ply"):
        out[f"box.{ext}"] = box.export(file_type=ext) if ext != "obj" else box.export(file_type="obj").encode()
    out["quad.glb"] = textured_quad(factor=[0.5, 1, 1, 1]).export(file_type="glb")
    return {k: v.encode() if isinstance(v, str) else v for k, v in out.items()}


MESH_SEEDS = mesh_seeds()

HEADER_LINES = st.sampled_from([
    "element vertex 999999999999", "element vertex -3", "element vertex 0", "element vertex 4 4",
    "property float", "property list uchar float x", "property list uchar int rot_0", "property half x",
    "format ascii 1.0", "format binary_big_endian 1.0", "format binary_little_endian 9", "format",
    "end_header", "", "property double x", "property uchar opacity", "element face 1", "element chunk 7",
    "element sh 4", "property uchar f_rest_0", "comment", "ply", "\x00\xff", "element vertex 1e3",
])


@st.composite
def mutated(draw, base: bytes) -> bytes:
    """`base` with a few bytes overwritten, cut short, spliced, or with a header line replaced."""
    kind = draw(st.sampled_from(["flip", "truncate", "header", "splice", "number"]))
    data = bytearray(base)
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    elif kind == "truncate":
        del data[draw(st.integers(0, len(data) - 1)):]
    elif kind == "splice":
        at = draw(st.integers(0, len(data)))
        data[at:at] = draw(st.binary(min_size=1, max_size=40))
    else:
        end = base.find(b"end_header")
        head_end = end if end > 0 else min(len(base), 400)
        lines = bytes(data[:head_end]).split(b"\n")
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "header":
            replacement = draw(st.one_of(HEADER_LINES, st.text(max_size=30))).encode("utf-8")
        else:  # change a number in the line (counts, property indices)
            replacement = lines[i].rsplit(b" ", 1)[0] + b" " + str(draw(st.integers(-2, 2**64))).encode()
        lines[i] = replacement
        data = bytearray(b"\n".join(lines) + bytes(data[head_end:]))
    return bytes(data)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


# ----------------------------------------------------------------------------- random bytes
@FAST
@given(data=st.binary(max_size=600))
def test_random_bytes_ply(folder, data):
    check(read_ply, folder / "random.ply", data)
    check(read_compressed_ply, folder / "random.ply", data)
    check(load_gaussians, folder / "random.ply", b"ply\n" + data)


@FAST
@given(data=st.binary(max_size=400))
def test_random_bytes_splat(folder, data):
    check(read_splat, folder / "random.splat", data)


@SLOW
@given(data=st.binary(max_size=400), ext=st.sampled_from(["obj", "glb", "gltf", "stl", "off", "ply"]))
def test_random_bytes_mesh(folder, data, ext):
    check(mesh_reader, folder / f"random.{ext}", data)


# ----------------------------------------------------------------------------- mutated files
@pytest.mark.parametrize("name", sorted(SEEDS))
@settings(max_examples=400, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_ply(folder, name, data):
    mutant = data.draw(mutated(SEEDS[name]))
    check(load_gaussians, folder / f"mutant_{name}", mutant)
    check(read_ply, folder / f"mutant_{name}", mutant)
    check(read_compressed_ply, folder / f"mutant_{name}", mutant)


@pytest.mark.parametrize("name", ["le.ply", "be.ply", "compressed.ply"])
@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_valid_header_random_body(folder, name, data):
    """Random values of the right size (NaN, inf, huge, denormal) behind a valid header."""
    head, body = SEEDS[name].split(b"end_header\n", 1)
    noise = data.draw(st.binary(min_size=len(body), max_size=len(body)))
    check(load_gaussians, folder / f"noise_{name}", head + b"end_header\n" + noise)


@FAST
@given(data=st.data())
def test_mutated_splat(folder, data):
    check(read_splat, folder / "mutant.splat", data.draw(mutated(splat_seed())))


@pytest.mark.parametrize("name", sorted(MESH_SEEDS))
@settings(max_examples=100, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_mesh(folder, name, data):
    check(mesh_reader, folder / f"mutant_{name}", data.draw(mutated(MESH_SEEDS[name])))


def test_seeds_are_valid(folder):
    for name, data in {**SEEDS, **MESH_SEEDS}.items():
        (folder / name).write_bytes(data)
        assert len(load_gaussians(folder / name, n_splats=64)) > 0, name
    (folder / "seed.splat").write_bytes(splat_seed())
    assert len(read_splat(folder / "seed.splat")) == 6


# ----------------------------------------------------------------------------- references out of the folder
FORBIDDEN_READS: list[str] = []
_WATCHING = [False]


def _watch_opens(event: str, args: tuple) -> None:
    if _WATCHING[0] and event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        FORBIDDEN_READS.append(os.path.realpath(os.fsdecode(args[0])))


sys.addaudithook(_watch_opens)  # records only while a test below sets _WATCHING


@st.composite
def escaping_uri(draw) -> str:
    """A uri that leaves the glTF file's folder or names a device: `..` runs, absolute paths,
    %-encoded separators and dots, a symlink in the folder, file: and device paths."""
    kind = draw(st.sampled_from(["dots", "absolute", "encoded", "link", "device", "file"]))
    if kind == "dots":
        return "/".join([draw(st.sampled_from(["..", ".", "sub", "sub/.."]))
                         for _ in range(draw(st.integers(1, 6)))] + ["..", "secret.bin"])
    if kind == "absolute":
        return "SECRET"
    if kind == "encoded":
        raw = draw(st.sampled_from(["../secret.bin", "sub/../../secret.bin", "/SECRET"]))
        return "".join(f"%{ord(c):02X}" if c in "./" and draw(st.booleans()) else c for c in raw)
    if kind == "link":
        return draw(st.sampled_from(["link_out.bin", "link_zero.bin"]))
    if kind == "device":
        return draw(st.sampled_from(["/dev/zero", "/dev/urandom", "/proc/self/mem"]))
    return "file://SECRET"


@pytest.mark.filterwarnings("ignore::UserWarning")  # the image cases warn that they fall back to a colour
@SLOW
@given(uri=escaping_uri(), image=st.booleans())
def test_references_never_leave_the_folder(tmp_path_factory, uri, image):
    """Buffers and images of a glTF may name only regular files in its own folder: an escaping
    uri is refused (buffers) or not used (an image), and nothing outside is ever opened."""
    from skinned_gltf_builder import build, write_gltf

    root = tmp_path_factory.mktemp("refs")
    secret = root / "secret.bin"
    built = build()
    secret.write_bytes(built.blob)
    model = root / "model" / "deep"
    (model / "sub").mkdir(parents=True)
    (model / "link_out.bin").symlink_to(secret)
    (model / "link_zero.bin").symlink_to("/dev/zero")
    path = write_gltf(model / "char.gltf", built, embedded=False)
    doc = json.loads(path.read_text())
    uri = uri.replace("SECRET", str(secret).lstrip("/") if uri.startswith("file://") else str(secret))
    if image:
        doc["images"] = [{"uri": uri}]
        doc["textures"] = [{"source": 0}]
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
        for mesh in doc["meshes"]:
            for primitive in mesh["primitives"]:
                primitive["material"] = 0
    else:
        doc["buffers"][0]["uri"] = uri
    path.write_text(json.dumps(doc))
    FORBIDDEN_READS.clear()
    _WATCHING[0] = True
    try:
        mesh_to_gaussians(path, n_splats=64)
    except DriveFormatError as exc:
        assert "char.gltf" in str(exc)
    else:
        assert image, f"a buffer at {uri!r} was accepted"
    finally:
        _WATCHING[0] = False
    outside = [p for p in FORBIDDEN_READS if p in (str(secret), "/dev/zero", "/dev/urandom", "/proc/self/mem")]
    assert not outside, outside


@pytest.mark.parametrize("mtllib", ["../secret.mtl", "SECRET", "link_out.mtl"])
def test_an_obj_material_library_outside_its_folder_is_not_read(tmp_path, mtllib):
    """An OBJ's `mtllib` (and so its textures) resolves only inside the OBJ's folder: one that
    leaves it is dropped (the mesh loads with default colours) and never opened."""
    secret = tmp_path / "secret.mtl"
    secret.write_text("newmtl red\nKd 1 0 0\n")
    model = tmp_path / "model"
    model.mkdir()
    (model / "link_out.mtl").symlink_to(secret)
    name = str(secret) if mtllib == "SECRET" else mtllib
    (model / "quad.obj").write_text(f"mtllib {name}\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl red\nf 1 2 3\nf 1 3 4\n")
    FORBIDDEN_READS.clear()
    _WATCHING[0] = True
    try:
        g = mesh_to_gaussians(model / "quad.obj", n_splats=64).gaussians
    finally:
        _WATCHING[0] = False
    assert str(secret) not in FORBIDDEN_READS
    assert not np.allclose(g.base_colors, [1, 0, 0], atol=0.05)  # not the outside material's red

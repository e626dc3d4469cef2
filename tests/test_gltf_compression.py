"""Compressed glTF geometry: EXT_meshopt_compression views (with fallback buffers), the meshopt
filters, KHR_mesh_quantization, KHR_draco_mesh_compression primitives, and the errors for bad
compressed data. Fixtures are encoded here by the `meshopt` and `DracoPy` wheels' own encoders;
the real VALID (meshopt) and Quaternius (Draco) files run when ../shared/data or the repository
mirrors are present."""

from __future__ import annotations

import copy
import csv
import json
import struct
import subprocess
import warnings
from pathlib import Path

import DracoPy
import meshopt
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.cli import main
from drive_core.errors import DriveError, DriveFormatError
from drive_core.io.gltf import RiggedMesh, load_rigged
from drive_core.io.gltf_document import read_gltf
from skinned_gltf_builder import DENSE_WEIGHTS, FACES, JOINT_WORLD, VERTICES, Built, build

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
MIRRORS = Path("/work/.mirror")
EXT = "EXT_meshopt_compression"


# ----------------------------------------------------------------------------- building files
def _pad(data: bytes, fill: bytes = b"\0") -> bytes:
    return data + fill * (-len(data) % 4)


def write_glb(path: Path, document: dict, blob: bytes) -> Path:
    """A GLB of `document` with `blob` as its BIN chunk (buffer 0)."""
    text = _pad(json.dumps(document).encode(), b" ")
    body = _pad(blob)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(body), 0x004E4942) + body
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
    return path


def _attributes(doc: dict) -> dict:
    return doc["meshes"][0]["primitives"][0]["attributes"]


def _view_of(doc: dict, accessor: int) -> int:
    return doc["accessors"][accessor]["bufferView"]


def meshopt_packed(built: Built, modes: dict[int, tuple[str, str]] | None = None) -> tuple[dict, bytes]:
    """(document, blob) with every bufferView of `built` compressed by meshopt into buffer 0 and
    its plain bytes moved to a fallback buffer 1 without data. modes: view -> (mode, filter);
    index views default to TRIANGLES, the rest to ATTRIBUTES with no filter."""
    doc = copy.deepcopy(built.document)
    modes = modes or {}
    index_view = _view_of(doc, doc["meshes"][0]["primitives"][0]["indices"])
    compressed, fallback_offset = b"", 0
    for v, view in enumerate(doc["bufferViews"]):
        mode, filt = modes.get(v, ("TRIANGLES" if v == index_view else "ATTRIBUTES", "NONE"))
        acc = next(a for a in doc["accessors"] if a["bufferView"] == v)
        raw = built.blob[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
        stride = view.get("byteStride") or len(raw) // acc["count"]
        rows = np.frombuffer(raw, np.uint8).reshape(acc["count"], stride)
        data = (meshopt.encode_gltf_buffer(rows.view(np.uint16 if stride == 2 else np.uint32).ravel(), mode)
                if mode != "ATTRIBUTES" else meshopt.encode_gltf_buffer(rows, mode))
        view["extensions"] = {EXT: {"buffer": 0, "byteOffset": len(compressed), "byteLength": len(data),
                                    "byteStride": stride, "mode": mode, "count": acc["count"],
                                    **({"filter": filt} if filt != "NONE" else {})}}
        view.update(buffer=1, byteOffset=fallback_offset)
        fallback_offset += _pad_len(view["byteLength"])
        compressed += _pad(data)
    doc["buffers"] = [{"byteLength": len(compressed)},
                      {"byteLength": fallback_offset, "extensions": {EXT: {"fallback": True}}}]
    doc["extensionsUsed"] = doc["extensionsRequired"] = [EXT]
    return doc, compressed


def _pad_len(n: int) -> int:
    return n + (-n % 4)


def _rigged_equal(a: RiggedMesh, b: RiggedMesh) -> None:
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(a.skeleton.positions, b.skeleton.positions)
    np.testing.assert_array_equal(a.skin.joint_index, b.skin.joint_index)
    np.testing.assert_array_equal(a.skin.joint_weight, b.skin.joint_weight)


def _dense(rigged: RiggedMesh) -> np.ndarray:
    """(V, 3) weights over root, mid, tip."""
    out = np.zeros((len(rigged.vertices), len(rigged.skeleton)))
    np.add.at(out, (np.arange(len(out))[:, None], rigged.skin.joint_index), rigged.skin.joint_weight)
    return out[:, [rigged.skeleton.index(n) for n in ("root", "mid", "tip")]]


# ----------------------------------------------------------------------------- meshopt
@pytest.mark.parametrize("weights", ["float", "ubyte"])
def test_meshopt_views_decode_to_the_uncompressed_file(tmp_path, weights):
    built = build(weights=weights)
    plain = load_rigged(write_glb(tmp_path / "plain.glb", built.document, built.blob))
    packed = load_rigged(write_glb(tmp_path / "packed.glb", *meshopt_packed(built)))
    _rigged_equal(plain, packed)
    np.testing.assert_allclose(packed.vertices, VERTICES, atol=1e-6)


def test_index_sequences_and_both_index_sizes_decode_exactly(tmp_path):
    indices = np.array([0, 1, 2, 7, 3, 9, 9, 4, 0], dtype=np.uint32)
    for mode, dtype, ctype in (("TRIANGLES", np.uint16, 5123), ("INDICES", np.uint16, 5123),
                               ("INDICES", np.uint32, 5125), ("TRIANGLES", np.uint32, 5125)):
        data = meshopt.encode_gltf_buffer(indices, mode)
        stride = np.dtype(dtype).itemsize
        doc = {"asset": {"version": "2.0"}, "extensionsUsed": [EXT],
               "buffers": [{"byteLength": len(data)}, {"byteLength": len(indices) * stride,
                                                       "extensions": {EXT: {"fallback": True}}}],
               "bufferViews": [{"buffer": 1, "byteLength": len(indices) * stride, "extensions": {EXT: {
                   "buffer": 0, "byteLength": len(data), "byteStride": stride, "mode": mode,
                   "count": len(indices)}}}],
               "accessors": [{"bufferView": 0, "componentType": ctype, "count": len(indices), "type": "SCALAR"}]}
        got = read_gltf(write_glb(tmp_path / "idx.glb", doc, data)).accessor(0, "indices")[:, 0]
        if mode == "TRIANGLES":  # the triangle codec may rotate a triangle's corners, keeping its winding
            got, want = _first_corner_lowest(got), _first_corner_lowest(indices)
            np.testing.assert_array_equal(got, want)
        else:
            np.testing.assert_array_equal(got, indices)


def _first_corner_lowest(indices: np.ndarray) -> np.ndarray:
    """(F, 3) triangles rotated so that each starts at its lowest index."""
    tri = indices.reshape(-1, 3)
    shift = np.argmin(tri, axis=1)
    return np.take_along_axis(tri, (shift[:, None] + np.arange(3)) % 3, axis=1)


def _filtered(tmp_path: Path, rows: np.ndarray, filt: str, ctype: int, kind: str, normalized: bool) -> np.ndarray:
    """The accessor read back from a one-view file whose `rows` (n, stride bytes) are the filter's input."""
    data = meshopt.encode_vertex_buffer(rows)
    n, stride = rows.shape
    doc = {"asset": {"version": "2.0"}, "extensionsUsed": [EXT], "extensionsRequired": [EXT],
           "buffers": [{"byteLength": len(data)}, {"byteLength": n * stride}],
           "bufferViews": [{"buffer": 1, "byteLength": n * stride, "byteStride": stride, "extensions": {EXT: {
               "buffer": 0, "byteLength": len(data), "byteStride": stride, "mode": "ATTRIBUTES", "filter": filt,
               "count": n}}}],
           "accessors": [{"bufferView": 0, "componentType": ctype, "count": n, "type": kind,
                          "normalized": normalized}]}
    return read_gltf(write_glb(tmp_path / f"{filt}.glb", doc, data)).accessor(0, filt)


def test_octahedral_filter_matches_hand_computed_normals(tmp_path):
    # (x, y, one, w) int8: one = 127 (K = 8); the last row lies in the lower hemisphere:
    # x = y = 64/127, z = 1 - 128/127 = -1/127; fold: x = y = 65/127; |v| = 0.723853;
    # out = round((0.511811, 0.511811, -0.007874) / 0.723853 * 127) = (90, 90, -1)
    rows = np.array([[0, 0, 127, 5], [127, 0, 127, 0], [0, -127, 127, -3], [64, 64, 127, 0]], np.int8)
    got = _filtered(tmp_path, rows.view(np.uint8), "OCTAHEDRAL", 5120, "VEC4", False)
    expected = np.array([[0, 0, 127, 5], [127, 0, 0, 0], [0, -127, 0, -3], [90, 90, -1, 0]])
    np.testing.assert_allclose(got, expected, atol=1)  # the specification allows one unit in the last place


def test_quaternion_filter_matches_hand_computed_rotations(tmp_path):
    # (a, b, c, one | maxcomp) int16 with one = 32767 (K = 16): maxcomp 3 puts w last;
    # a = 16384/32767 / sqrt(2) = 0.353564, w = sqrt(1 - a^2) = 0.935410
    one = 32767 & ~3
    rows = np.array([[0, 0, 0, one | 3], [0, 0, 0, one | 0], [16384, 0, 0, one | 3]], np.int16)
    got = _filtered(tmp_path, rows.view(np.uint8).reshape(3, 8), "QUATERNION", 5122, "VEC4", True)
    expected = np.array([[0, 0, 0, 1], [1, 0, 0, 0], [0.353564, 0, 0, 0.935410]])
    np.testing.assert_allclose(got, expected, atol=1.5 / 32767)


def test_exponential_filter_matches_hand_computed_floats(tmp_path):
    def word(e: int, m: int) -> int:
        return ((e & 0xFF) << 24) | (m & 0xFFFFFF)
    # 3 * 2^-1, -5 * 2^2, 0, 2^20 * 2^-20, 7 * 2^10
    words = np.array([[word(-1, 3), word(2, -5)], [word(0, 0), word(-20, 1 << 20)], [word(10, 7), word(0, -1)]],
                     np.uint32)
    got = _filtered(tmp_path, words.view(np.uint8).reshape(3, 8), "EXPONENTIAL", 5126, "VEC2", False)
    np.testing.assert_array_equal(got, [[1.5, -20.0], [0.0, 1.0], [7168.0, -1.0]])


# ----------------------------------------------------------------------------- KHR_mesh_quantization
def _quantized(built: Built, rigid: bool) -> tuple[dict, bytes, np.ndarray]:
    """(document, blob, expected file-coordinate vertices): POSITION as int16 normalised (skinned:
    the dequantising scale folded into the inverse bind matrices) or uint16 integers (rigid: the
    mesh node's scale and translation dequantise), meshopt-compressed with an 8-byte stride."""
    doc = copy.deepcopy(built.document)
    lo, hi = VERTICES.min(axis=0), VERTICES.max(axis=0)
    if rigid:
        step = np.where(hi > lo, (hi - lo) / 65535.0, 1.0)  # the ladder is flat in z
        q = np.round((VERTICES - lo) / step).astype(np.uint16)
        del doc["nodes"][5]["skin"]
        doc["nodes"][5].update(translation=lo.tolist(), scale=step.tolist())
        expected, ctype, normalized = lo + q * step, 5123, False
    else:
        scale = np.abs(VERTICES).max()
        q = np.round(VERTICES / scale * 32767).astype(np.int16)
        expected, ctype, normalized = q / 32767 * scale, 5122, True
    rows = np.zeros((len(q), 4), q.dtype)
    rows[:, :3] = q
    blob = bytearray(built.blob)
    position = _attributes(doc)["POSITION"]
    view = doc["bufferViews"][_view_of(doc, position)]
    view.update(byteOffset=len(blob), byteLength=rows.nbytes, byteStride=8)
    blob += rows.tobytes()
    doc["accessors"][position].update(componentType=ctype, normalized=normalized)
    doc["accessors"][position].pop("min"), doc["accessors"][position].pop("max")
    if not rigid:
        ibm = doc["accessors"][doc["skins"][0]["inverseBindMatrices"]]
        ibm_view = doc["bufferViews"][ibm["bufferView"]]
        start = ibm_view["byteOffset"]
        mats = np.frombuffer(built.blob[start:start + 3 * 64], np.float32).reshape(3, 4, 4).transpose(0, 2, 1)
        mats = (mats.astype(np.float64) @ np.diag([scale, scale, scale, 1.0])).transpose(0, 2, 1)
        blob[start:start + 3 * 64] = mats.astype(np.float32).tobytes()
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    return doc, bytes(blob), expected


@pytest.mark.parametrize("rigid", [False, True])
def test_quantized_positions_are_dequantized(tmp_path, rigid):
    built = build()
    doc, blob, expected = _quantized(built, rigid)
    plain = load_rigged(write_glb(tmp_path / "quantized.glb", doc, blob))
    packed_doc, packed_blob = meshopt_packed(Built(doc, blob, expected))
    packed_doc["extensionsRequired"] = packed_doc["extensionsUsed"] = [EXT, "KHR_mesh_quantization"]
    packed = load_rigged(write_glb(tmp_path / "packed.glb", packed_doc, packed_blob))
    _rigged_equal(plain, packed)
    tolerance = (np.ptp(VERTICES, axis=0).max() / 65535 if rigid else np.abs(VERTICES).max() / 32767)  # one step
    np.testing.assert_allclose(packed.vertices, VERTICES, atol=tolerance)
    np.testing.assert_allclose(packed.vertices, expected, atol=1e-5)
    if not rigid:
        np.testing.assert_allclose(_dense(packed), DENSE_WEIGHTS, atol=1e-6)


# ----------------------------------------------------------------------------- Draco
def draco_packed(built: Built, bits: int = 14) -> tuple[dict, bytes]:
    """(document, blob) with the ladder primitive Draco-encoded (ids: POSITION 7, JOINTS_0 3, WEIGHTS_0 4)
    and its POSITION, JOINTS_0, WEIGHTS_0 and indices accessors left without data."""
    doc = copy.deepcopy(built.document)
    primitive = doc["meshes"][0]["primitives"][0]
    attrs = primitive["attributes"]
    blob = built.blob

    def plain(accessor: int, dtype) -> np.ndarray:
        view = doc["bufferViews"][_view_of(doc, accessor)]
        return np.frombuffer(blob[view["byteOffset"]:view["byteOffset"] + view["byteLength"]], dtype)

    positions = plain(attrs["POSITION"], np.float32).reshape(-1, 3)
    joints = plain(attrs["JOINTS_0"], np.uint8).reshape(-1, 4)
    weights = plain(attrs["WEIGHTS_0"], np.float32).reshape(-1, 4)
    faces = plain(primitive["indices"], np.uint16).reshape(-1, 3).astype(np.uint32)
    data = DracoPy.encode(positions, faces, quantization_bits=bits, preserve_order=True,
                          generic_attributes={3: joints, 4: weights})
    uid = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(data).attributes}[0]
    for accessor in (attrs["POSITION"], attrs["JOINTS_0"], attrs["WEIGHTS_0"], primitive["indices"]):
        del doc["accessors"][accessor]["bufferView"]
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
    primitive["extensions"] = {"KHR_draco_mesh_compression": {
        "bufferView": len(doc["bufferViews"]) - 1, "attributes": {"POSITION": uid, "JOINTS_0": 3, "WEIGHTS_0": 4}}}
    doc["buffers"][0]["byteLength"] = len(blob) + len(data)
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    return doc, blob + data


def test_draco_primitive_decodes_positions_joints_weights_and_indices(tmp_path):
    built = build()
    plain = load_rigged(write_glb(tmp_path / "plain.glb", built.document, built.blob))
    draco = load_rigged(write_glb(tmp_path / "draco.glb", *draco_packed(built)))
    np.testing.assert_array_equal(draco.faces, FACES)
    np.testing.assert_allclose(draco.vertices, VERTICES, atol=np.ptp(VERTICES) / 2 ** 13)
    np.testing.assert_array_equal(draco.skin.joint_index, plain.skin.joint_index)
    np.testing.assert_allclose(draco.skin.joint_weight, plain.skin.joint_weight, atol=1e-6)
    np.testing.assert_allclose(draco.skeleton.positions, JOINT_WORLD, atol=1e-6)


# ----------------------------------------------------------------------------- bad input
def _refused(path: Path, match: str) -> str:
    with pytest.raises(DriveFormatError, match=match) as info:
        load_rigged(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    return message


def _packed_variant(tmp_path: Path, name: str, edit) -> Path:
    doc, blob = meshopt_packed(build())
    blob = edit(doc, bytearray(blob))
    return write_glb(tmp_path / name, doc, bytes(blob))


def _position_ext(doc: dict) -> dict:
    return doc["bufferViews"][_view_of(doc, _attributes(doc)["POSITION"])]["extensions"][EXT]


def test_corrupt_meshopt_data_is_one_line_naming_the_file(tmp_path):
    def corrupt(doc, blob):
        blob[_position_ext(doc)["byteOffset"]] = 0x00  # the attribute stream's header byte
        return blob
    _refused(_packed_variant(tmp_path, "corrupt.glb", corrupt), r"bufferView 0 \(EXT_meshopt_compression\): cannot "
                                                                 "decode ATTRIBUTES data")

    def shorten(doc, blob):
        _position_ext(doc)["byteLength"] -= 9
        return blob
    _refused(_packed_variant(tmp_path, "short.glb", shorten), "cannot decode ATTRIBUTES data")


def test_truncated_or_misdeclared_meshopt_views_are_refused_before_decoding(tmp_path):
    def past_end(doc, blob):
        _position_ext(doc)["byteLength"] += 4096
        return blob
    _refused(_packed_variant(tmp_path, "past.glb", past_end), "runs past the end of buffer 0")

    def huge(doc, blob):  # a billion elements from a few hundred bytes: refused without allocating
        ext = _position_ext(doc)
        ext["count"] = 10 ** 9
        doc["bufferViews"][0]["byteLength"] = 10 ** 9 * ext["byteStride"]
        return blob
    _refused(_packed_variant(tmp_path, "huge.glb", huge), "cannot hold 1000000000 elements")

    def mismatch(doc, blob):
        doc["bufferViews"][0]["byteLength"] += 12
        return blob
    _refused(_packed_variant(tmp_path, "mismatch.glb", mismatch), "is not count 10 x byteStride 12")

    def bad_stride(doc, blob):
        _position_ext(doc)["filter"] = "QUATERNION"
        return blob
    _refused(_packed_variant(tmp_path, "stride.glb", bad_stride), "do not fit mode ATTRIBUTES")

    def plain_view_in_fallback(doc, blob):
        del doc["bufferViews"][0]["extensions"]
        return blob
    _refused(_packed_variant(tmp_path, "fallback.glb", plain_view_in_fallback), "fallback buffer without data")


def test_corrupt_draco_data_and_unknown_required_extensions_are_refused(tmp_path):
    doc, blob = draco_packed(build())
    view = doc["bufferViews"][-1]
    broken = bytearray(blob)
    broken[view["byteOffset"]:view["byteOffset"] + 8] = b"garbage!"
    _refused(write_glb(tmp_path / "draco.glb", doc, bytes(broken)), "mesh 0 primitive 0: cannot decode Draco data")
    view["byteLength"] += 64
    _refused(write_glb(tmp_path / "cut.glb", doc, blob),
             f"bufferView {len(doc['bufferViews']) - 1} runs past the end of its buffer")
    built = build()
    unknown = copy.deepcopy(built.document)
    unknown["extensionsRequired"] = unknown["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
    _refused(write_glb(tmp_path / "inst.glb", unknown, built.blob), "requires extension EXT_mesh_gpu_instancing, "
                                                                    "which the importer does not support")
    harmless = copy.deepcopy(built.document)
    harmless["extensionsRequired"] = harmless["extensionsUsed"] = ["EXT_texture_webp", "KHR_materials_unlit"]
    assert len(load_rigged(write_glb(tmp_path / "webp.glb", harmless, built.blob)).vertices) == 10


def test_drive_import_of_corrupt_compressed_file_is_one_line_and_writes_nothing(tmp_path, capsys):
    def corrupt(doc, blob):
        blob[_position_ext(doc)["byteOffset"]] = 0x00
        return blob
    src = _packed_variant(tmp_path, "corrupt.glb", corrupt)
    out = tmp_path / "out.rig.json"
    assert main(["import", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corrupt.glb" in err[0] and "cannot decode" in err[0]
    assert not list(tmp_path.glob("out.*"))


MUTATE = settings(max_examples=60, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
NUMBERS = st.one_of(st.integers(-2, 2 ** 33), st.sampled_from([0, 1, 3, 4, 8, 255, 256, 257]), st.none(),
                    st.text(max_size=3))


@MUTATE
@given(data=st.data())
def test_mutated_compression_fields_raise_only_drive_errors(tmp_path, data):
    draco = data.draw(st.booleans())
    doc, blob = draco_packed(build()) if draco else meshopt_packed(build())
    if draco:
        target = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
        key = data.draw(st.sampled_from(["bufferView", "POSITION", "JOINTS_0"]))
        (target if key == "bufferView" else target["attributes"])[key] = data.draw(NUMBERS)
    else:
        target = doc["bufferViews"][data.draw(st.integers(0, len(doc["bufferViews"]) - 1))]["extensions"][EXT]
        target[data.draw(st.sampled_from(["buffer", "byteOffset", "byteLength", "byteStride", "count"]))] = \
            data.draw(NUMBERS)
    path = write_glb(tmp_path / "mutated.glb", doc, blob)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            load_rigged(path)
        except DriveFormatError as exc:
            assert "mutated.glb" in str(exc) and "\n" not in str(exc)
        except DriveError:
            pass


@pytest.mark.filterwarnings("ignore:.*no skin weight")
def test_nan_weight_rows_are_read_as_unweighted_vertices(tmp_path):
    # some real exporters (Quaternius' Bee, Crab, Wasp) write all-NaN WEIGHTS_0 rows
    built = build()
    weights = built.document["accessors"][_attributes(built.document)["WEIGHTS_0"]]
    start = built.document["bufferViews"][weights["bufferView"]]["byteOffset"]
    blob = bytearray(built.blob)
    blob[start:start + 16] = np.full(4, np.nan, np.float32).tobytes()  # vertex 0
    with pytest.warns(UserWarning, match="1 vertices have NaN weights"):
        rigged = load_rigged(write_glb(tmp_path / "nan.glb", built.document, bytes(blob)))
    assert rigged.skin.joint_weight[0, 0] == 1.0 and np.all(np.isfinite(rigged.skin.joint_weight))


# ----------------------------------------------------------------------------- real files
def _manifest_file(tmp_path: Path, repo: str, name_part: str) -> Path:
    """A manifest row's file written from its repository's mirror; skips when either is absent."""
    manifest = SHARED / "real" / "real_characters.tsv"
    git_dir = MIRRORS / repo.replace("/", "+") / "repo"
    if not manifest.exists() or not git_dir.exists():
        pytest.skip(f"{manifest} or {git_dir} is not available")
    with manifest.open() as f:
        row = next(r for r in csv.DictReader(f, delimiter="\t") if r["repo"] == repo and name_part in r["path_in_repo"])
    out = tmp_path / Path(row["path_in_repo"]).name
    out.write_bytes(subprocess.run(["git", f"--git-dir={git_dir}", "show", f"{row['commit']}:{row['path_in_repo']}"],
                                   capture_output=True, check=True).stdout)
    return out


def _declared_vertex_count(path: Path) -> int:
    doc = read_gltf(path).gltf
    return sum(doc.accessors[p.attributes.POSITION].count for n in doc.nodes if n.mesh is not None and n.skin is not None
               for p in doc.meshes[n.mesh].primitives)


def test_real_valid_avatar_decodes_to_a_standing_human():
    path = SHARED / "rigged" / "valid_Black_M_1_Busi_plain.glb"
    if not path.exists():
        pytest.skip(f"{path} is not available (../shared/data is absent)")
    rigged = load_rigged(path)
    assert rigged.humanoid and rigged.naming == "mixamo"
    assert len(rigged.vertices) == _declared_vertex_count(path)
    height = np.ptp(rigged.vertices[:, 1])
    assert 1.4 < height < 2.1 and abs(rigged.vertices[:, 1].min()) < 0.05
    sk = rigged.skeleton
    hips, head = sk.positions[sk.index("J_Bip_C_Hips"), 1], sk.positions[sk.index("J_Bip_C_Head"), 1]
    assert 0.45 * height < hips < 0.6 * height < head
    np.testing.assert_allclose(rigged.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)


def test_real_draco_quaternius_character_imports(tmp_path):
    path = _manifest_file(tmp_path, "trebeljahr/quaternius-showcase", "Enemy_ExtraSmall")
    assert "KHR_draco_mesh_compression" in read_gltf(path).gltf.extensionsRequired
    rigged = load_rigged(path)
    assert len(rigged.vertices) == _declared_vertex_count(path) and len(rigged.faces) > 0
    assert rigged.faces.max() < len(rigged.vertices) and len(rigged.skeleton) == 5
    doc = read_gltf(path)
    for mesh in doc.gltf.meshes:  # decoded positions span the bounds that the accessors declare
        for primitive in mesh.primitives:
            acc = doc.gltf.accessors[primitive.attributes.POSITION]
            positions = doc.accessor(primitive.attributes.POSITION, "POSITION")
            np.testing.assert_allclose(positions.min(axis=0), acc.min, atol=1e-3 * np.ptp(positions))
            np.testing.assert_allclose(positions.max(axis=0), acc.max, atol=1e-3 * np.ptp(positions))

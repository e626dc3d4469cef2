"""glTF splats (KHR_gaussian_splatting): our writer's round trip, splat-transform's GLB against its
source PLY, `drive export glb` files read back as splats, node transforms, the COLOR_0 fallback,
meshes still sampled as meshes, and bad input."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.errors import DriveError, DriveFormatError
from drive_core.io import load_gaussians, read_ply, save_gaussians
from drive_core.io.gltf_export import rigged_glb
from drive_core.io.gltf_splats import splat_glb
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton
from test_io_ply import random_gaussians

FIXTURES = Path(__file__).parent / "fixtures" / "splat_transform"
EXT = "KHR_gaussian_splatting"
#: splat-transform writes glTF in its own +Y-up frame: PLY coordinates turned half a turn about z.
PLY_TO_GLTF = np.diag([-1.0, -1.0, 1.0, 1.0])


def split_glb(data: bytes) -> tuple[dict, bytes]:
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    return doc, data[20 + length + 8:]


def join_glb(doc: dict, blob: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_round_trip_is_float32_exact(tmp_path, degree):
    g = random_gaussians(n=300, degree=degree, normals=False, seed=degree)
    save_gaussians(tmp_path / "s.glb", g)
    back = load_gaussians(tmp_path / "s.glb")
    assert back.sh_degree == degree
    np.testing.assert_array_equal(back.means, g.means)
    np.testing.assert_array_equal(back.sh, g.sh)
    np.testing.assert_allclose(back.log_scales, g.log_scales, atol=1e-6)  # stored linear
    np.testing.assert_allclose(back.opacities, g.opacities, atol=1e-6)  # stored activated
    np.testing.assert_allclose(np.abs(np.sum(back.unit_quats * g.unit_quats, axis=1)), 1.0, atol=1e-6)


def test_attributes_follow_the_extension(tmp_path):
    g = random_gaussians(n=10, degree=1, normals=False)
    doc, blob = split_glb(splat_glb(g))
    primitive = doc["meshes"][0]["primitives"][0]
    assert primitive["mode"] == 0 and EXT in primitive["extensions"] and doc["extensionsUsed"] == [EXT]

    def accessor(name):
        acc = doc["accessors"][primitive["attributes"][name]]
        view = doc["bufferViews"][acc["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc["type"]]
        return np.frombuffer(blob, "<f4", acc["count"] * width, view["byteOffset"]).reshape(acc["count"], -1)

    np.testing.assert_allclose(accessor(f"{EXT}:SCALE"), g.scales, rtol=1e-6)
    np.testing.assert_allclose(accessor(f"{EXT}:ROTATION"), g.unit_quats[:, [1, 2, 3, 0]], atol=1e-7)
    np.testing.assert_allclose(accessor(f"{EXT}:OPACITY")[:, 0], g.opacities, atol=1e-7)
    np.testing.assert_array_equal(accessor(f"{EXT}:SH_DEGREE_1_COEF_2"), g.sh[:, 3])


def test_splat_transform_fixture_matches_its_source():
    src = read_ply(FIXTURES / "donut_4k.ply").transformed(PLY_TO_GLTF)
    g = load_gaussians(FIXTURES / "donut_4k.glb")
    np.testing.assert_array_equal(g.means, src.means)
    np.testing.assert_array_equal(g.sh, src.sh)
    np.testing.assert_allclose(g.log_scales, src.log_scales, atol=1e-5)
    np.testing.assert_allclose(g.opacities, src.opacities, atol=1e-6)
    np.testing.assert_allclose(g.covariances(), src.covariances(), atol=1e-10)


def test_rigged_export_reads_back_as_its_splats(tmp_path):
    g = random_gaussians(n=50, degree=2, normals=False)
    skeleton = Skeleton(names=("hips", "spine"), parents=np.array([-1, 0]), positions=[[0, 1, 0], [0, 1.5, 0]],
                        groups=("body", "body"))
    skin = SkinWeights(points=g.means, joint_index=np.zeros((50, 4), np.int32),
                       joint_weight=np.tile([1.0, 0, 0, 0], (50, 1)))
    (tmp_path / "rigged.glb").write_bytes(rigged_glb(skeleton, skin, gaussians=g))
    back = load_gaussians(tmp_path / "rigged.glb")  # skinned: the bind pose, no node transform
    np.testing.assert_array_equal(back.means, g.means)
    np.testing.assert_allclose(back.log_scales, g.log_scales, atol=1e-6)
    assert back.sh_degree == 2


def test_unskinned_node_transform_is_applied(tmp_path):
    g = random_gaussians(n=20, degree=1, normals=False)
    doc, blob = split_glb(splat_glb(g))
    doc["nodes"] = [{"children": [1], "translation": [1.0, 2.0, 3.0]}, {"mesh": 0, "scale": [2.0, 2.0, 2.0]}]
    (tmp_path / "t.glb").write_bytes(join_glb(doc, blob))
    back = load_gaussians(tmp_path / "t.glb")
    np.testing.assert_allclose(back.means, 2.0 * g.means + [1.0, 2.0, 3.0], atol=1e-5)
    np.testing.assert_allclose(back.log_scales, g.log_scales + np.log(2.0), atol=1e-5)


def test_colour_fallback_from_normalised_color_0(tmp_path):
    g = random_gaussians(n=8, degree=0, normals=False)
    doc, blob = split_glb(splat_glb(g))
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    rgba = np.array([[255, 0, 51, 128]] * 8, np.uint8).tobytes()
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(rgba)})
    doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1, "componentType": 5121, "count": 8,
                             "type": "VEC4", "normalized": True})
    attrs["COLOR_0"] = len(doc["accessors"]) - 1
    del attrs[f"{EXT}:OPACITY"], attrs[f"{EXT}:SH_DEGREE_0_COEF_0"]
    blob += rgba
    doc["buffers"][0]["byteLength"] = len(blob)
    (tmp_path / "c.glb").write_bytes(join_glb(doc, blob))
    back = load_gaussians(tmp_path / "c.glb")
    np.testing.assert_allclose(back.base_colors, np.tile([1.0, 0.0, 0.2], (8, 1)), atol=1e-6)
    np.testing.assert_allclose(back.opacities, 128 / 255, atol=1e-6)


def test_mesh_glb_is_still_sampled(tmp_path):
    import trimesh

    trimesh.creation.box().export(tmp_path / "box.glb")
    g = load_gaussians(tmp_path / "box.glb", n_splats=200)
    assert len(g) == 200
    assert np.abs(g.means).max() <= 0.5 + 1e-4


# ----------------------------------------------------------------------------- bad input
def bad(tmp_path, doc: dict, blob: bytes) -> str:
    (tmp_path / "bad.glb").write_bytes(join_glb(doc, blob))
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(tmp_path / "bad.glb")
    assert "bad.glb" in str(info.value)
    return str(info.value)


def test_bad_primitives(tmp_path):
    base = splat_glb(random_gaussians(n=12, degree=1, normals=False))
    doc, blob = split_glb(base)
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    changed = json.loads(json.dumps(doc))
    del changed["meshes"][0]["primitives"][0]["attributes"][f"{EXT}:SCALE"]
    assert "lacks" in bad(tmp_path, changed, blob)
    changed = json.loads(json.dumps(doc))
    changed["meshes"][0]["primitives"][0]["mode"] = 4
    assert "POINTS" in bad(tmp_path, changed, blob)
    changed = json.loads(json.dumps(doc))
    changed["accessors"][attrs[f"{EXT}:SCALE"]]["count"] = 11
    assert "shape" in bad(tmp_path, changed, blob)
    scale_view = doc["bufferViews"][doc["accessors"][attrs[f"{EXT}:SCALE"]]["bufferView"]]
    negative = bytearray(blob)
    negative[scale_view["byteOffset"]:scale_view["byteOffset"] + 4] = struct.pack("<f", -1.0)
    assert "negative" in bad(tmp_path, doc, bytes(negative))
    nan = bytearray(blob)
    nan[scale_view["byteOffset"]:scale_view["byteOffset"] + 4] = struct.pack("<f", float("nan"))
    assert "NaN" in bad(tmp_path, doc, bytes(nan))
    changed = json.loads(json.dumps(doc))
    changed["accessors"][attrs["POSITION"]]["count"] = 10 ** 11
    assert "runs past" in bad(tmp_path, changed, blob)


SEED = splat_glb(random_gaussians(n=6, degree=1, normals=False))


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_mutated_files(tmp_path_factory, data):
    raw = bytearray(SEED)
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    path = tmp_path_factory.mktemp("fuzz") / "m.glb"
    path.write_bytes(bytes(raw[: data.draw(st.integers(0, len(raw)))]))
    try:
        g = load_gaussians(path, n_splats=16)
    except DriveFormatError as exc:
        assert "m.glb" in str(exc)
        return
    except DriveError:  # a mutated file that is no longer a splat file is sampled as a mesh
        return
    assert len(g) > 0


def test_splat_glb_is_not_taken_for_a_mesh(tmp_path):
    import trimesh

    from drive_core.io import declares_splats
    from drive_core.workflows.character import is_mesh_file

    save_gaussians(tmp_path / "s.glb", random_gaussians(n=5, degree=0, normals=False))
    trimesh.creation.box().export(tmp_path / "box.glb")
    (tmp_path / "broken.glb").write_bytes(b"glTF" + bytes(30))
    assert declares_splats(tmp_path / "s.glb") and not is_mesh_file(tmp_path / "s.glb")
    assert not declares_splats(tmp_path / "box.glb") and is_mesh_file(tmp_path / "box.glb")
    assert not declares_splats(tmp_path / "broken.glb") and not declares_splats(tmp_path / "missing.glb")

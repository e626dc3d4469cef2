"""Base colours from glTF materials: factor x texel at known texture coordinates (PNG and WebP
images, the three wrap modes, KHR_texture_transform, texCoord, COLOR_0), a meshopt-compressed
file with quantized coordinates that trimesh cannot read, and broken, oversized or outside
images falling back to the factor colour with a warning."""

from __future__ import annotations

import copy
import io
import json
import struct
import warnings
import zlib
from pathlib import Path

import meshopt
import numpy as np
import pytest
from PIL import Image

from drive_core.data.rigged_sample import rigged_sample
from drive_core.io.gltf_materials import (CLAMP_TO_EDGE, MAX_TEXTURE_BYTES, MIRRORED_REPEAT, REPEAT, decode_image,
                                          sample_texture)
from drive_core.io.mesh import DEFAULT_RGB, mesh_to_gaussians
from skinned_gltf_builder import build

# 2 x 2 RGBA texture; row 0 is the top of the image, where glTF's v = 0 is
TEXELS = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]],
                   [[0, 0, 255, 255], [255, 255, 255, 255]]], dtype=np.uint8)
RED, GREEN, BLUE, WHITE = TEXELS[0, 0], TEXELS[0, 1], TEXELS[1, 0], TEXELS[1, 1]
FACTOR = (0.5, 1.0, 0.25, 1.0)
MESHOPT = "EXT_meshopt_compression"


# ----------------------------------------------------------------------------- building files
def _pad(data: bytes, fill: bytes = b"\0") -> bytes:
    return data + fill * (-len(data) % 4)


def _image(kind: str) -> bytes:
    out = io.BytesIO()
    Image.fromarray(TEXELS, "RGBA").save(out, format=kind, **({"lossless": True} if kind == "WEBP" else {}))
    return out.getvalue()


def _huge_png(width: int, height: int) -> bytes:
    """A PNG header declaring width x height pixels (no pixel data: it must never be decoded)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b"")


class _Glb:
    """The skinned ladder of skinned_gltf_builder with views appended to its buffer."""

    def __init__(self):
        built = build()
        self.doc, self.blob = copy.deepcopy(built.document), bytearray(built.blob)
        self.attributes = self.doc["meshes"][0]["primitives"][0]["attributes"]

    def view(self, data: bytes, buffer: int = 0) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc["bufferViews"].append({"buffer": buffer, "byteOffset": len(self.blob), "byteLength": len(data)})
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, values: np.ndarray, ctype: int, kind: str, normalized: bool = False) -> int:
        acc = {"bufferView": self.view(values.tobytes()), "componentType": ctype, "count": len(values), "type": kind}
        self.doc["accessors"].append(acc | ({"normalized": True} if normalized else {}))
        return len(self.doc["accessors"]) - 1

    def write(self, path: Path) -> Path:
        self.doc["buffers"][0]["byteLength"] = len(self.blob)
        text, body = _pad(json.dumps(self.doc).encode(), b" "), _pad(bytes(self.blob))
        chunks = (struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(body), 0x004E4942) + body)
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)
        return path


def textured_ladder(uv=(1.25, -0.25), image: bytes | None = None, wrap=(REPEAT, REPEAT), info_extra=None,
                    uv1=None, color0=None, uri: str | None = None) -> _Glb:
    """A ladder whose 10 vertices all sit at texture coordinate `uv` (one texel everywhere), its
    material FACTOR times the 2 x 2 texture `image` (PNG by default) from a bufferView, or the
    file `uri`; uv1 adds TEXCOORD_1, color0 a COLOR_0 (RGBA floats), info_extra keys of the
    baseColorTexture."""
    glb = _Glb()
    glb.attributes["TEXCOORD_0"] = glb.accessor(np.tile(np.float32(uv), (10, 1)), 5126, "VEC2")
    if uv1 is not None:
        glb.attributes["TEXCOORD_1"] = glb.accessor(np.tile(np.float32(uv1), (10, 1)), 5126, "VEC2")
    if color0 is not None:
        glb.attributes["COLOR_0"] = glb.accessor(np.tile(np.float32(color0), (10, 1)), 5126, "VEC4")
    source = {"uri": uri} if uri else {"bufferView": glb.view(_image("PNG") if image is None else image),
                                       "mimeType": "image/png"}
    glb.doc["images"] = [source]
    glb.doc["samplers"] = [{"wrapS": wrap[0], "wrapT": wrap[1]}]
    glb.doc["textures"] = [{"source": 0, "sampler": 0}]
    glb.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": list(FACTOR),
                                                      "baseColorTexture": {"index": 0, **(info_extra or {})}}}]
    glb.doc["meshes"][0]["primitives"][0]["material"] = 0
    return glb


def _colours(path: Path) -> np.ndarray:
    """(N, 3) splat colours of the file through `drive render`'s path and the training sample's."""
    rendered = mesh_to_gaussians(path, n_splats=200, seed=1).gaussians.base_colors
    sample = rigged_sample(path, n_splats=200, seed=1)
    assert sample.textured_parts == 1
    np.testing.assert_allclose(sample.gaussians.base_colors, rendered, atol=1e-6)
    return rendered


def _expected(texel: np.ndarray, extra=(1.0, 1.0, 1.0)) -> np.ndarray:
    return np.asarray(FACTOR[:3]) * texel[:3] / 255.0 * np.asarray(extra)


# ----------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("wrap, texels", [
    ((REPEAT, REPEAT), (BLUE, WHITE, GREEN)),
    ((MIRRORED_REPEAT, MIRRORED_REPEAT), (GREEN, RED, GREEN)),
    ((CLAMP_TO_EDGE, CLAMP_TO_EDGE), (GREEN, BLUE, GREEN)),
    ((CLAMP_TO_EDGE, REPEAT), (WHITE, BLUE, GREEN)),
])
def test_nearest_texels_follow_the_wrap_modes(wrap, texels):
    # u 1.25 -> texel column 2, v -0.25 -> row -1; u -0.25 -> column -1, v 1.75 -> row 3
    uv = np.array([[1.25, -0.25], [-0.25, 1.75], [0.75, 0.25]])
    np.testing.assert_array_equal(sample_texture(TEXELS, uv, wrap) * 255, np.array(texels, dtype=float))


def test_nan_and_huge_coordinates_stay_inside_the_texture():
    got = sample_texture(TEXELS, np.array([[np.nan, np.inf], [-1e30, 1e30]]), (MIRRORED_REPEAT, CLAMP_TO_EDGE))
    assert got.shape == (2, 4) and np.all((got >= 0) & (got <= 1))


# ----------------------------------------------------------------------------- files
@pytest.mark.parametrize("kind", ["PNG", "WEBP"])
@pytest.mark.parametrize("wrap, texel", [((REPEAT, REPEAT), BLUE), ((MIRRORED_REPEAT, MIRRORED_REPEAT), GREEN),
                                         ((CLAMP_TO_EDGE, CLAMP_TO_EDGE), GREEN)])
def test_file_colour_is_factor_times_texel(tmp_path, kind, wrap, texel):
    path = textured_ladder(image=_image(kind), wrap=wrap).write(tmp_path / "ladder.glb")
    np.testing.assert_allclose(_colours(path), np.tile(_expected(texel), (200, 1)), atol=1e-6)


def test_webp_source_is_preferred_to_the_plain_one(tmp_path):
    glb = textured_ladder(uv=(0.25, 0.25))  # red in the PNG
    flipped = io.BytesIO()
    Image.fromarray(TEXELS[::-1].copy(), "RGBA").save(flipped, format="WEBP", lossless=True)  # blue there
    glb.doc["images"].append({"bufferView": glb.view(flipped.getvalue()), "mimeType": "image/webp"})
    glb.doc["textures"][0]["extensions"] = {"EXT_texture_webp": {"source": 1}}
    np.testing.assert_allclose(_colours(glb.write(tmp_path / "webp.glb")), np.tile(_expected(BLUE), (200, 1)),
                               atol=1e-6)


@pytest.mark.parametrize("transform, texel", [
    ({"offset": [0.5, 0.0], "texCoord": 1}, WHITE),  # TEXCOORD_1 (0.25, 0.75) + 0.5 in u
    ({"rotation": np.pi / 2}, RED),  # (0.75, 0.25) -> (0.25, -0.75)
    ({"scale": [1.0, 3.0]}, WHITE),  # (0.75, 0.25) -> (0.75, 0.75)
])
def test_texture_transform_and_texcoord(tmp_path, transform, texel):
    glb = textured_ladder(uv=(0.75, 0.25), uv1=(0.25, 0.75), info_extra={"extensions": {
        "KHR_texture_transform": transform}})
    np.testing.assert_allclose(_colours(glb.write(tmp_path / "t.glb")), np.tile(_expected(texel), (200, 1)), atol=1e-6)


def test_texcoord_set_and_vertex_colours_multiply(tmp_path):
    glb = textured_ladder(uv=(0.75, 0.25), uv1=(0.25, 0.75), info_extra={"texCoord": 1}, color0=(0.5, 0.5, 1.0, 1.0))
    np.testing.assert_allclose(_colours(glb.write(tmp_path / "c.glb")),
                               np.tile(_expected(BLUE, (0.5, 0.5, 1.0)), (200, 1)), atol=1e-6)


def test_meshopt_file_with_quantized_coordinates_is_coloured(tmp_path):
    """TEXCOORD_0 as normalised uint16 (KHR_mesh_quantization) in a meshopt-compressed view whose
    fallback buffer holds no data: trimesh cannot read such a file."""
    glb = textured_ladder(uv=(0.75, 0.25))
    acc = glb.doc["accessors"][glb.attributes["TEXCOORD_0"]]
    rows = np.tile(np.round(np.array([0.75, 0.25]) * 65535).astype(np.uint16), (10, 1))
    data = meshopt.encode_gltf_buffer(rows.view(np.uint8).reshape(10, 4), "ATTRIBUTES")
    glb.blob += b"\0" * (-len(glb.blob) % 4)
    glb.doc["bufferViews"].append({"buffer": 1, "byteOffset": 0, "byteLength": 40, "extensions": {MESHOPT: {
        "buffer": 0, "byteOffset": len(glb.blob), "byteLength": len(data), "byteStride": 4,
        "mode": "ATTRIBUTES", "count": 10}}})
    glb.blob += data
    acc.update(bufferView=len(glb.doc["bufferViews"]) - 1, componentType=5123, normalized=True)
    glb.doc["buffers"].append({"byteLength": 40, "extensions": {MESHOPT: {"fallback": True}}})
    glb.doc["extensionsUsed"] = glb.doc["extensionsRequired"] = [MESHOPT, "KHR_mesh_quantization"]
    path = glb.write(tmp_path / "packed.glb")
    np.testing.assert_allclose(_colours(path), np.tile(_expected(GREEN), (200, 1)), atol=1e-6)


def test_image_file_beside_a_gltf_is_read(tmp_path):
    (tmp_path / "tex.png").write_bytes(_image("PNG"))
    path = textured_ladder(uri="tex.png").write(tmp_path / "uri.glb")
    np.testing.assert_allclose(_colours(path), np.tile(_expected(BLUE), (200, 1)), atol=1e-6)


@pytest.mark.parametrize("image, uri, problem", [
    (b"not an image at all", None, "cannot decode"),
    (_huge_png(9000, 9000), None, "over the limit"),
    (None, "../outside.png", "outside the file's folder"),
    (None, "missing.png", "cannot read"),
])
def test_broken_image_warns_and_gives_the_factor_colour(tmp_path, image, uri, problem):
    (tmp_path / "outside.png").write_bytes(_image("PNG"))
    folder = tmp_path / "model"
    folder.mkdir()
    path = textured_ladder(image=image, uri=uri).write(folder / "broken.glb")
    with pytest.warns(UserWarning, match=problem):
        colours = _colours(path)
    np.testing.assert_allclose(colours, np.tile(FACTOR[:3], (200, 1)), atol=1e-6)


def test_oversized_image_is_refused_before_decoding():
    side = int(np.sqrt(MAX_TEXTURE_BYTES / 4)) + 1
    with pytest.raises(ValueError, match="over the limit"):
        decode_image(_huge_png(side, side))
    np.testing.assert_array_equal(decode_image(_image("PNG")), TEXELS)


def test_primitive_without_material_keeps_the_neutral_colour(tmp_path):
    glb = _Glb()
    path = glb.write(tmp_path / "plain.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sample = rigged_sample(path, n_splats=50)
    assert sample.textured_parts == 0
    np.testing.assert_allclose(sample.gaussians.base_colors, np.tile(DEFAULT_RGB, (50, 1)), atol=1e-6)

"""PlayCanvas compressed PLY: bit layout on hand-packed words, round trips within quantisation
through the library's encoder, detection by load_gaussians, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.io.compressed_ply import encode_compressed_ply
from drive_core.errors import DriveFormatError
from drive_core.io import load_gaussians, read_compressed_ply, save_gaussians
from drive_core.sh import SH_C0
from test_io_ply import random_gaussians

BOUNDS = ("min_x", "min_y", "min_z", "max_x", "max_y", "max_z",
          "min_scale_x", "min_scale_y", "min_scale_z", "max_scale_x", "max_scale_y", "max_scale_z")


def hand_file(words: list[tuple[int, int, int, int]], chunk: list[float], colors: list[float] | None = None,
              sh: list[list[int]] | None = None) -> bytes:
    props = list(BOUNDS) + (["min_r", "min_g", "min_b", "max_r", "max_g", "max_b"] if colors else [])
    head = ["ply", "format binary_little_endian 1.0", "element chunk 1"] + [f"property float {p}" for p in props]
    head += [f"element vertex {len(words)}"] + [f"property uint packed_{p}" for p in ("position", "rotation",
                                                                                       "scale", "color")]
    body = np.array(chunk + (colors or []), "<f4").tobytes() + np.array(words, "<u4").tobytes()
    if sh:
        head += [f"element sh {len(sh)}"] + [f"property uchar f_rest_{i}" for i in range(len(sh[0]))]
        body += np.array(sh, np.uint8).tobytes()
    return "\n".join(head + ["end_header", ""]).encode() + body


CHUNK = [0, 10, 20, 1, 12, 24, -5, -4, -3, -1, 0, 1]


def test_hand_packed_words_decode_per_the_layout(tmp_path):
    position = (2047 << 21) | (0 << 11) | 1023  # x = max, y = min, z ~ middle
    scale = (0 << 21) | (1023 << 11) | 2047  # x = min, y = max, z = max
    # largest = rot_2 (index 2); the others (rot_0, rot_1, rot_3) all at the unorm midpoint ~ 0
    rotation = (2 << 30) | (512 << 20) | (512 << 10) | 512
    color = (255 << 24) | (0 << 16) | (51 << 8) | 255
    (tmp_path / "hand.ply").write_bytes(hand_file([(position, rotation, scale, color)], CHUNK))
    g = load_gaussians(tmp_path / "hand.ply")
    np.testing.assert_allclose(g.means[0], [1, 10, 20 + 4 * 1023 / 2047], rtol=1e-6)
    np.testing.assert_allclose(g.log_scales[0], [-5, 0, 1], atol=1e-6)
    np.testing.assert_allclose(g.unit_quats[0], [0, 0, 1, 0], atol=2e-3)
    assert np.argmax(np.abs(g.quats[0])) == 2
    np.testing.assert_allclose(g.sh[0, 0], (np.array([1.0, 0.0, 0.2]) - 0.5) / SH_C0, atol=1e-5)
    assert g.opacities[0] > 0.99 and np.isfinite(g.opacity_logits[0])


def test_rotation_bit_order(tmp_path):
    # which = 0 (w largest); the first 10-bit field (bits 20-29) is rot_1, the last (bits 0-9) rot_3
    a = int(round((0.3 / np.sqrt(2) + 0.5) * 1023))
    rotation = (0 << 30) | (a << 20) | (511 << 10) | 511
    (tmp_path / "rot.ply").write_bytes(hand_file([(0, rotation, 0, 0)], CHUNK))
    q = read_compressed_ply(tmp_path / "rot.ply").quats[0]
    np.testing.assert_allclose(q[1], 0.3, atol=2e-3)
    np.testing.assert_allclose(q[[2, 3]], 0.0, atol=2e-3)
    np.testing.assert_allclose(q[0], np.sqrt(1 - 0.09), atol=2e-3)


def test_chunk_colour_range_and_sh_decode(tmp_path):
    color = (0 << 24) | (255 << 16) | (128 << 8) | 0
    sh = [[0, 255, 128] + [127] * 6]
    (tmp_path / "c.ply").write_bytes(hand_file([(0, 0, 0, color)], CHUNK, colors=[0.2, 0.2, 0.2, 0.4, 0.6, 1.0], sh=sh))
    g = read_compressed_ply(tmp_path / "c.ply")
    rgb = np.array([0.2, 0.6, 0.2 + 0.8 * 128 / 255])
    np.testing.assert_allclose(g.sh[0, 0], (rgb - 0.5) / SH_C0, atol=1e-5)
    assert g.sh_degree == 1
    # f_rest_0..2 are the red channel's 3 coefficients (channel-major)
    np.testing.assert_allclose(g.sh[0, 1:, 0], [-4.0, 4.0, (128.5 / 256 - 0.5) * 8], atol=1e-6)
    np.testing.assert_allclose(g.sh[0, 1:, 1:], (127.5 / 256 - 0.5) * 8, atol=1e-6)
    assert g.opacities[0] < 0.01 and np.isfinite(g.opacity_logits[0])


@pytest.mark.parametrize("degree", [0, 1, 3])
@pytest.mark.parametrize("chunk_colors", [True, False])
@pytest.mark.parametrize("byte_order", ["<", ">"])
def test_round_trip_within_quantisation(tmp_path, degree, chunk_colors, byte_order):
    n = 600  # three chunks, the last one partial
    g = random_gaussians(n=n, degree=degree, normals=False, seed=degree)
    g = g.replace(sh=np.clip(g.sh, -1.7, 1.7))  # DC colours in [0, 1] (needed without chunk colours)
    (tmp_path / "c.ply").write_bytes(encode_compressed_ply(g, chunk_colors, byte_order))
    back = load_gaussians(tmp_path / "c.ply")
    assert len(back) == n and back.sh_degree == degree
    chunks = np.arange(n) // 256
    for values, decoded, bits in ((g.means, back.means, (11, 10, 11)), (g.log_scales, back.log_scales, (11, 10, 11))):
        for c in range(3):
            ranges = np.array([np.ptp(values[chunks == k, c]) for k in range(3)])[chunks]
            step = ranges / ((1 << bits[c]) - 1)
            assert np.all(np.abs(decoded[:, c] - values[:, c]) <= 0.5 * step + 1e-5)
    colour_step = (np.array([np.ptp(g.base_colors[chunks == k], axis=0) for k in range(3)])[chunks]
                   if chunk_colors else np.ones((n, 3))) / 255
    assert np.all(np.abs(back.base_colors - g.base_colors) <= 0.5 * colour_step + 1e-5)
    keep = (g.opacities > 0.01) & (g.opacities < 0.99)
    assert np.all(np.abs(back.opacities[keep] - g.opacities[keep]) <= 0.5 / 255 + 1e-5)
    dots = np.abs(np.sum(back.unit_quats * g.unit_quats, axis=1))
    assert dots.min() > 0.9999
    if degree:
        assert np.all(np.abs(back.sh[:, 1:] - g.sh[:, 1:]) <= 4 / 256 + 1e-6)


def test_saved_by_name_and_read_back_within_quantisation(tmp_path):
    """save_gaussians writes a compressed PLY for a name ending .compressed.ply (as `drive
    convert` does), in the splats' order, and a plain .ply stays lossless."""
    g = random_gaussians(n=300, degree=2, normals=False, seed=3)
    save_gaussians(tmp_path / "c.compressed.ply", g)
    save_gaussians(tmp_path / "c.ply", g)
    assert b"element chunk 2" in (tmp_path / "c.compressed.ply").read_bytes()[:2000]
    back = load_gaussians(tmp_path / "c.compressed.ply")
    span = np.ptp(g.means, axis=0)
    assert np.all(np.abs(back.means - g.means) <= span / 1023 + 1e-5)  # 10 bits at worst, per chunk
    np.testing.assert_array_equal(load_gaussians(tmp_path / "c.ply").means, g.means)


def bad(tmp_path, data: bytes, name: str = "squeezed.ply") -> str:
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(path)
    assert name in str(info.value)
    return str(info.value)


def valid(n: int = 300, degree: int = 1) -> bytes:
    return encode_compressed_ply(random_gaussians(n=n, degree=degree, normals=False))


def test_truncated(tmp_path):
    assert "truncated" in bad(tmp_path, valid()[:-7])


def test_chunk_count_mismatch(tmp_path):
    assert "chunks" in bad(tmp_path, valid().replace(b"element chunk 2", b"element chunk 1"))


def test_missing_packed_property(tmp_path):
    msg = bad(tmp_path, valid().replace(b"property uint packed_scale\n", b"property uint packed_scalf\n"))
    assert "packed_scale" in msg


def test_partial_chunk_colours(tmp_path):
    assert "max_b" in bad(tmp_path, valid().replace(b"property float max_b\n", b"property float max_q\n"))


def test_bad_sh_element(tmp_path):
    data = valid(degree=1)
    assert "9, 24 or 45" in bad(tmp_path, data.replace(b"property uchar f_rest_8\n", b"property uchar g_8\n"))
    assert "rows" in bad(tmp_path, data.replace(b"element sh 300", b"element sh 299"))


def test_nan_chunk_bounds(tmp_path):
    data = bytearray(valid())
    start = data.index(b"end_header\n") + 11
    data[start:start + 4] = np.array([np.nan], "<f4").tobytes()
    assert "NaN" in bad(tmp_path, bytes(data))


def test_zero_splats(tmp_path):
    data = valid().replace(b"element chunk 2", b"element chunk 0").replace(b"element vertex 300", b"element vertex 0")
    assert "no splats" in bad(tmp_path, data)


def test_packed_words_must_be_32_bit(tmp_path):
    assert "32-bit" in bad(tmp_path, valid().replace(b"property uint packed_color", b"property uchar packed_color"))

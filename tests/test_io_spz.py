"""Niantic SPZ: the byte layout on hand-packed files, round trips within the quantisation of
each version, the splat-transform fixtures against their source PLY, and bad input."""

from __future__ import annotations

import gzip
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io import load_gaussians, read_ply, save_gaussians
from drive_core.io.spz import AXIS_FLIP, COLOR_SCALE, decode_spz, spz_bytes
from drive_core.rotation import quat_to_matrix
from test_io_ply import random_gaussians

FIXTURES = Path(__file__).parent / "fixtures" / "splat_transform"
FLIP = AXIS_FLIP[:3, :3]


def legacy(version: int, n: int, degree: int, bits: int, blocks: list[bytes], flags: int = 0) -> bytes:
    head = struct.pack("<IIIBBBB", 0x5053474E, version, n, degree, bits, flags, 0)
    return gzip.compress(head + b"".join(blocks))


def one_splat(rotation: bytes, version: int = 3, sh: bytes = b"", degree: int = 0) -> bytes:
    # x = 1.5, y = -2 (two's complement), z = 1/4096 at 12 fraction bits
    pos = (6144).to_bytes(3, "little") + ((1 << 24) - 8192).to_bytes(3, "little") + (1).to_bytes(3, "little")
    return legacy(version, 1, degree, 12, [pos, bytes([255]), bytes([255, 0, 128]), bytes([0, 160, 255]),
                                           rotation, sh])


def test_hand_packed_fields_decode_per_the_layout(tmp_path):
    word = (3 << 30)  # w largest, x = y = z = 0
    (tmp_path / "a.spz").write_bytes(one_splat(word.to_bytes(4, "little")))
    g = load_gaussians(tmp_path / "a.spz")
    # stored right-up-back; read in PLY axes (y and z negated)
    np.testing.assert_allclose(g.means[0], [1.5, 2.0, -1 / 4096], atol=1e-7)
    np.testing.assert_allclose(g.log_scales[0], [-10.0, 0.0, 255 / 16 - 10], atol=1e-6)
    np.testing.assert_allclose(g.sh[0, 0], (np.array([255, 0, 128]) / 255 - 0.5) / COLOR_SCALE, atol=1e-5)
    assert g.opacities[0] == pytest.approx(254.5 / 255, abs=1e-6)  # 255 is kept half a step in
    np.testing.assert_allclose(np.abs(quat_to_matrix(g.quats[:1])[0]), np.eye(3), atol=1e-6)


def _rotation_twin(xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix the file holds, turned into PLY axes."""
    return FLIP @ quat_to_matrix(np.asarray(xyzw, dtype=np.float64)[[3, 0, 1, 2]][None])[0]


def test_smallest_three_bit_order():
    # largest = y (index 1); fields in order x (bits 20-29), z, w (bits 0-9): sign bit 9, then 9 bits
    mag = round(0.3 / np.sqrt(0.5) * 511)
    word = (1 << 30) | (((1 << 9) | mag) << 20) | (0 << 10) | mag
    g = decode_spz(one_splat(word.to_bytes(4, "little")), "r.spz")
    x, w = -mag / 511 * np.sqrt(0.5), mag / 511 * np.sqrt(0.5)
    expected = _rotation_twin(np.array([x, np.sqrt(1 - x * x - w * w), 0.0, w]))
    np.testing.assert_allclose(quat_to_matrix(g.quats)[0], expected, atol=1e-6)


def test_version_2_first_three():
    g = decode_spz(one_splat(bytes([166, 128, 0]), version=2), "v2.spz")  # x ~ 0.3, y ~ 0, z = -1 ... w rebuilt
    xyz = np.array([166, 128, 0]) / 127.5 - 1
    w = np.sqrt(max(0.0, 1 - np.sum(xyz ** 2)))
    np.testing.assert_allclose(quat_to_matrix(g.quats)[0], _rotation_twin(np.append(xyz, w) / np.linalg.norm(
        np.append(xyz, w))), atol=1e-5)


def test_version_1_half_float_positions():
    pos = np.array([1.5, -2.0, 0.25], "<f2").tobytes()
    data = legacy(1, 1, 0, 0, [pos, bytes([128]), bytes(3), bytes(3), bytes(3)])
    np.testing.assert_allclose(decode_spz(data, "v1.spz").means[0], [1.5, 2.0, -0.25])


def test_sh_is_coefficient_major_with_channels_inner():
    sh = bytes(range(100, 109))  # degree 1: coefficient 0 (r, g, b), coefficient 1 ...
    g = decode_spz(one_splat(bytes(4), sh=sh, degree=1), "sh.spz")
    raw = (np.arange(100, 109).reshape(3, 3) - 128) / 128  # (coefficient, channel) in the file's axes
    # a half turn about x negates the y- and z-odd degree-1 basis functions (-y, z, -x order)
    np.testing.assert_allclose(g.sh[0, 1:], raw * np.array([-1, -1, 1])[:, None], atol=1e-6)


QUANT = {  # the largest error each field may have after a round trip (see docs/formats.md)
    "means": 0.5 / 4096, "log_scales": 0.5 / 16, "opacity": 0.5 / 255, "dc": 0.5 / (COLOR_SCALE * 255),
    "sh1": 4.5 / 128, "sh_rest": 8.5 / 128,  # rounding to 1/128, then to a bucket of 8 or 16 of those
}


@pytest.mark.parametrize("version", [2, 3, 4])
@pytest.mark.parametrize("degree", [0, 1, 3])
def test_round_trip_within_quantisation(tmp_path, version, degree):
    if version == 4:
        pytest.importorskip("zstandard")
    g = random_gaussians(n=400, degree=degree, normals=False, seed=degree)
    g = g.replace(sh=np.clip(g.sh, -0.99, 0.99) * np.where(np.arange(g.sh.shape[1]) == 0, 3.0, 1.0)[None, :, None],
                  log_scales=np.clip(g.log_scales, -9.9, 5.9))
    save_gaussians(tmp_path / "r.spz", g, spz_version=version)
    back = load_gaussians(tmp_path / "r.spz")
    assert len(back) == len(g) and back.sh_degree == degree
    assert np.abs(back.means - g.means).max() <= QUANT["means"] + 1e-7
    assert np.abs(back.log_scales - g.log_scales).max() <= QUANT["log_scales"] + 1e-6
    keep = (g.opacities > 0.002) & (g.opacities < 0.998)
    assert np.abs(back.opacities - g.opacities)[keep].max() <= QUANT["opacity"] + 1e-6
    assert np.abs(back.sh[:, 0] - g.sh[:, 0]).max() <= QUANT["dc"] + 1e-5
    if degree:
        assert np.abs(back.sh[:, 1:4] - g.sh[:, 1:4]).max() <= QUANT["sh1"] + 1e-6
        assert np.abs(back.sh[:, 4:] - g.sh[:, 4:]).max(initial=0) <= QUANT["sh_rest"] + 1e-6
    dots = np.abs(np.sum(back.unit_quats * g.unit_quats, axis=1))
    assert dots.min() > (0.99 if version == 2 else 0.99999)


def test_large_coordinates_use_fewer_fraction_bits():
    g = random_gaussians(n=20, degree=0, normals=False)
    g = g.replace(means=g.means * 5000.0)
    back = decode_spz(spz_bytes(g), "big.spz")
    assert np.abs(back.means - g.means).max() <= 0.5 / 256  # 8 fraction bits fit 15,000 units
    with pytest.raises(DriveValueError):
        spz_bytes(g.replace(means=g.means * 1e6))


@pytest.mark.parametrize("name", ["donut_4k.v3.spz", "donut_4k.spz"])
def test_splat_transform_fixture_matches_its_source(name):
    if name == "donut_4k.spz":
        pytest.importorskip("zstandard")
    src, g = read_ply(FIXTURES / "donut_4k.ply"), load_gaussians(FIXTURES / name)
    assert len(g) == len(src) and g.sh_degree == 0
    assert np.abs(g.means - src.means).max() <= QUANT["means"] + 1e-7
    assert np.abs(g.log_scales - src.log_scales).max() <= QUANT["log_scales"] + 1e-6
    assert np.abs(g.opacities - src.opacities).max() <= QUANT["opacity"] + 1e-6
    in_range = np.all(np.abs(src.sh[:, 0]) < 127 / (COLOR_SCALE * 255), axis=1)  # others clamp to the byte
    assert in_range.mean() > 0.99
    assert np.abs(g.sh[in_range, 0] - src.sh[in_range, 0]).max() <= QUANT["dc"] + 1e-5
    # the quaternions differ by the axis turn; the Gaussians' shapes agree
    rel = np.abs(g.covariances() - src.covariances()).max(axis=(1, 2)) / np.exp(2 * src.log_scales.max(axis=1))
    assert rel.max() < np.exp(2 * QUANT["log_scales"]) - 1 + 1e-3


def test_our_file_reads_like_splat_transform_reads_its_own(tmp_path):
    src = read_ply(FIXTURES / "donut_4k.ply")
    ours, theirs = decode_spz(spz_bytes(src), "o.spz"), load_gaussians(FIXTURES / "donut_4k.v3.spz")
    np.testing.assert_array_equal(ours.means, theirs.means)
    np.testing.assert_array_equal(ours.log_scales, theirs.log_scales)
    np.testing.assert_array_equal(ours.sh, theirs.sh)


# ----------------------------------------------------------------------------- bad input
def bad(tmp_path, data: bytes, name: str = "bad.spz") -> str:
    (tmp_path / name).write_bytes(data)
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(tmp_path / name)
    assert name in str(info.value)
    return str(info.value)


def valid(version: int = 3, degree: int = 1) -> bytes:
    return spz_bytes(random_gaussians(n=50, degree=degree, normals=False), version)


def test_not_spz(tmp_path):
    assert "not an SPZ" in bad(tmp_path, b"hello world")
    assert "NGSP" in bad(tmp_path, gzip.compress(b"PLY!" + bytes(40)))


def test_truncated(tmp_path):
    data = gzip.decompress(valid())
    assert "truncated" in bad(tmp_path, gzip.compress(data[:-10]))
    assert "truncated" in bad(tmp_path, valid()[:-12])
    assert "more data" in bad(tmp_path, gzip.compress(data + bytes(10)))


def test_header_claiming_many_points_is_refused_before_allocating(tmp_path):
    head = struct.pack("<IIIBBBB", 0x5053474E, 3, 2_000_000_000, 3, 12, 0, 0)
    assert "more than" in bad(tmp_path, gzip.compress(head + bytes(100)))
    v4 = struct.pack("<IIIBBBBI12s", 0x5053474E, 4, 100_000_000, 0, 12, 0, 5, 32, bytes(12))
    assert "more than" in bad(tmp_path, v4 + bytes(200))


def test_bad_header_fields(tmp_path):
    data = bytearray(gzip.decompress(valid()))
    for offset, value, words in ((4, 9, "version 9"), (12, 7, "SH degree 7"), (8, 0, "0 points")):
        changed = bytearray(data)
        changed[offset] = value
        if offset == 8:
            changed[8:12] = bytes(4)
        assert words in bad(tmp_path, gzip.compress(bytes(changed)))


def test_gzip_bomb_is_not_inflated(tmp_path):
    head = struct.pack("<IIIBBBB", 0x5053474E, 3, 1000, 0, 12, 0, 0)
    bomb = gzip.compress(head + bytes(50_000_000))  # 50 MB of zeros in ~50 kB
    assert "more data" in bad(tmp_path, bomb)


def test_version_4_stream_table(tmp_path):
    pytest.importorskip("zstandard")
    data = bytearray(valid(4))
    toc = 32
    changed = bytearray(data)
    changed[toc + 8:toc + 16] = (12345).to_bytes(8, "little")  # uncompressed size of the positions
    assert "declares 12345 bytes" in bad(tmp_path, bytes(changed))
    assert "streams" in bad(tmp_path, bytes(data[:15] + bytes([2]) + data[16:]))
    assert "after the last stream" in bad(tmp_path, bytes(data) + b"x")
    assert "truncated" in bad(tmp_path, bytes(data[:-5]))


def test_version_4_without_zstandard_is_one_clear_error(tmp_path, monkeypatch):
    import drive_core.io.spz as spz

    monkeypatch.setattr(spz, "_zstd", lambda: None)
    head = struct.pack("<IIIBBBBI12s", 0x5053474E, 4, 10, 0, 12, 0, 5, 32, bytes(12))
    table = np.array([[4, 90], [4, 10], [4, 30], [4, 30], [4, 40]], "<u8").tobytes()
    assert "zstandard" in bad(tmp_path, head + table + bytes(20))


SEEDS = {"v2.spz": valid(2), "v3.spz": valid(3, degree=3)}


@settings(max_examples=300, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.sampled_from(sorted(SEEDS)), data=st.data())
def test_fuzz_mutated_files(tmp_path_factory, seed, data):
    raw = bytearray(gzip.decompress(SEEDS[seed]))
    for _ in range(data.draw(st.integers(1, 4))):
        pos = data.draw(st.integers(0, len(raw) - 1))
        raw[pos] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(raw)))
    compressed = gzip.compress(bytes(raw[:cut])) if data.draw(st.booleans()) else SEEDS[seed][:cut]
    path = tmp_path_factory.mktemp("fuzz") / "m.spz"
    path.write_bytes(compressed)
    try:
        g = load_gaussians(path)
    except DriveFormatError as exc:
        assert "m.spz" in str(exc)
        return
    assert len(g) > 0 and np.all(np.isfinite(g.means))


@settings(max_examples=200, deadline=None, database=None)
@given(st.binary(max_size=300))
def test_fuzz_random_bytes(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("fuzz") / "r.spz"
    path.write_bytes(blob)
    with pytest.raises(DriveFormatError, match="r.spz"):
        load_gaussians(path)

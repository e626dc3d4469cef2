""".splat (antimatter15): the documented byte layout, round trips within quantisation, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.errors import DriveFormatError
from drive_core.io import load_gaussians, read_splat, save_gaussians, write_splat
from drive_core.io.splat import SPLAT_DTYPE
from drive_core.sh import SH_C0
from test_io_ply import SPLATS, random_gaussians


def record(pos=(1.0, 2.0, 3.0), scale=(0.5, 1.0, 2.0), rgba=(255, 128, 0, 255), rot=(255, 128, 128, 128)) -> bytes:
    r = np.zeros(1, SPLAT_DTYPE)
    r["position"], r["scale"], r["rgba"], r["rotation"] = pos, scale, rgba, rot
    return r.tobytes()


def bad(tmp_path, data: bytes, name: str = "broken.splat") -> str:
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(path)
    assert name in str(info.value)
    return str(info.value)


def test_layout_is_32_bytes():
    assert SPLAT_DTYPE.itemsize == 32


def test_decodes_a_hand_made_record(tmp_path):
    (tmp_path / "one.splat").write_bytes(record())
    g = read_splat(tmp_path / "one.splat")
    assert len(g) == 1 and g.sh_degree == 0 and not g.extras
    np.testing.assert_array_equal(g.means[0], [1, 2, 3])
    np.testing.assert_allclose(g.scales[0], [0.5, 1.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(g.sh[0, 0], (np.array([255, 128, 0]) / 255 - 0.5) / SH_C0, rtol=1e-6)
    np.testing.assert_allclose(g.unit_quats[0], [1, 0, 0, 0], atol=1e-7)
    assert 0.99 < g.opacities[0] < 1.0 and np.isfinite(g.opacity_logits[0])


def test_alpha_zero_and_full_give_finite_logits(tmp_path):
    (tmp_path / "a.splat").write_bytes(record(rgba=(0, 0, 0, 0)) + record(rgba=(0, 0, 0, 255)))
    g = read_splat(tmp_path / "a.splat")
    assert np.all(np.isfinite(g.opacity_logits))
    assert g.opacities[0] < 0.01 and g.opacities[1] > 0.99


def test_zero_scale_is_clamped(tmp_path):
    (tmp_path / "z.splat").write_bytes(record(scale=(0.0, 1.0, 1.0)))
    assert np.all(np.isfinite(read_splat(tmp_path / "z.splat").log_scales))


def test_round_trip_within_quantisation(tmp_path):
    g = random_gaussians(n=300, degree=2, seed=3)
    g = g.replace(sh=np.clip(g.sh, -1.7, 1.7))  # colours inside [0, 1] so they are not clipped
    save_gaussians(tmp_path / "g.splat", g)
    assert (tmp_path / "g.splat").stat().st_size == 300 * 32
    back = load_gaussians(tmp_path / "g.splat")
    assert back.sh_degree == 0 and not back.extras
    np.testing.assert_array_equal(back.means, g.means)
    np.testing.assert_allclose(back.log_scales, g.log_scales, atol=1e-5)
    np.testing.assert_allclose(back.base_colors, g.base_colors, atol=0.5 / 255 + 1e-6)
    keep = (g.opacities > 0.01) & (g.opacities < 0.99)
    np.testing.assert_allclose(back.opacities[keep], g.opacities[keep], atol=0.5 / 255 + 1e-6)
    dots = np.abs(np.sum(back.unit_quats * g.unit_quats, axis=1))
    assert dots.min() > 0.999
    # writing what was read changes nothing but (re-normalised) rotation bytes, by at most 1
    write_splat(tmp_path / "again.splat", back)
    first, again = (np.frombuffer((tmp_path / f).read_bytes(), SPLAT_DTYPE) for f in ("g.splat", "again.splat"))
    for field in ("position", "scale", "rgba"):
        np.testing.assert_array_equal(again[field], first[field])
    assert np.abs(again["rotation"].astype(int) - first["rotation"]).max() <= 1


def test_size_not_multiple_of_32(tmp_path):
    assert "multiple of 32" in bad(tmp_path, record() + b"\x00" * 5)
    assert "multiple of 32" in bad(tmp_path, record()[:31])


def test_empty_file(tmp_path):
    assert "no splats" in bad(tmp_path, b"")


@pytest.mark.parametrize("field", ["pos", "scale"])
def test_non_finite(tmp_path, field):
    assert "NaN" in bad(tmp_path, record(**{field: (1.0, np.nan, 1.0)}))
    assert "NaN" in bad(tmp_path, record(**{field: (np.inf, 1.0, 1.0)}))


def test_negative_scale(tmp_path):
    assert "negative" in bad(tmp_path, record() + record(scale=(-1.0, 1.0, 1.0)))


def test_missing_file(tmp_path):
    with pytest.raises(DriveFormatError, match="gone.splat"):
        read_splat(tmp_path / "gone.splat")


def test_real_file_converted(tmp_path):
    path = SPLATS / "loadersgl_train-1000.ply"
    if not path.exists():
        pytest.skip(f"{path} not present")
    g = load_gaussians(path)
    save_gaussians(tmp_path / "train.splat", g)
    back = load_gaussians(tmp_path / "train.splat")
    assert len(back) == 1000
    np.testing.assert_array_equal(back.means, g.means)
    np.testing.assert_allclose(back.base_colors, g.base_colors, atol=0.5 / 255 + 1e-6)

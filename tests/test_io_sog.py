"""PlayCanvas SOG v2: the texture layout on a hand-made file, lossless WebP, round trips within
the codebook quantisation, the splat-transform fixtures (zip and meta.json folder), bad input."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image
from scipy.spatial import cKDTree

from drive_core.errors import DriveFormatError
from drive_core.io import load_gaussians, read_ply, save_gaussians
from drive_core.io.sog import _webp, fit_codebook, sog_files
from test_io_ply import random_gaussians

FIXTURES = Path(__file__).parent / "fixtures" / "splat_transform"


def webp(pixels: list[list[int]], width: int = 2) -> bytes:
    return _webp(np.array(pixels, dtype=np.uint8), width, multiple=1)


def hand_sog(tmp_path: Path, quat_alpha: int = 252, label: int = 1, count: int = 2) -> Path:
    """Two splats with hand-picked bytes; SH degree 1 from a two-entry palette."""
    books = np.linspace(-1.0, 1.0, 256).tolist()
    meta = {
        "version": 2, "count": count,
        "means": {"mins": [0.0, -1.0, 0.0], "maxs": [1.0, 1.0, 2.0], "files": ["means_l.webp", "means_u.webp"]},
        "scales": {"codebook": [-5.0 + i / 64 for i in range(256)], "files": ["scales.webp"]},
        "quats": {"files": ["quats.webp"]},
        "sh0": {"codebook": books, "files": ["sh0.webp"]},
        "shN": {"count": 2, "bands": 1, "codebook": books, "files": ["shN_centroids.webp", "shN_labels.webp"]},
    }
    files = {
        # splat 0: q = 0xFFFF, 0x0000, 0x8000; splat 1: all 0x0100
        "means_l.webp": webp([[255, 0, 0, 255], [0, 0, 0, 255]]),
        "means_u.webp": webp([[255, 0, 128, 255], [1, 1, 1, 255]]),
        # splat 0: w largest, x y z at the byte midpoint (~0); splat 1: z largest, w = x = 0, y = max
        "quats.webp": webp([[128, 128, 128, quat_alpha], [128, 128, 255, 255]]),
        "scales.webp": webp([[0, 64, 255, 255], [1, 2, 3, 255]]),
        "sh0.webp": webp([[0, 255, 128, 255], [10, 20, 30, 0]]),
        # entry e's coefficient j at pixel (e * 3 + j, 0)
        "shN_centroids.webp": webp([[0, 0, 0, 255]] * 3 + [[255, 128, 0, 255], [1, 2, 3, 255], [4, 5, 6, 255]]
                                   + [[0, 0, 0, 255]] * (64 * 3 - 6), width=64 * 3),
        "shN_labels.webp": webp([[0, 0, 0, 255], [label & 255, label >> 8, 0, 255]]),
        "meta.json": json.dumps(meta).encode(),
    }
    path = tmp_path / "hand.sog"
    with zipfile.ZipFile(path, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return path


def test_hand_made_file_decodes_per_the_layout(tmp_path):
    g = load_gaussians(hand_sog(tmp_path))
    assert len(g) == 2 and g.sh_degree == 1
    logged = np.array([[1.0, -1.0, 2 * 0x8000 / 65535], [0x0100 / 65535, -1 + 2 * 0x0100 / 65535, 2 * 0x0100 / 65535]])
    np.testing.assert_allclose(g.means, np.sign(logged) * np.expm1(np.abs(logged)), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(g.log_scales[0], [-5.0, -4.0, -5 + 255 / 64], atol=1e-6)
    small = (128 / 255 * 2 - 1) / np.sqrt(2)
    np.testing.assert_allclose(g.quats[0], [np.sqrt(1 - 3 * small ** 2), small, small, small], atol=1e-6)
    big = (255 / 255 * 2 - 1) / np.sqrt(2)
    np.testing.assert_allclose(g.quats[1, [0, 1, 2]], [small, small, big], atol=1e-6)
    np.testing.assert_allclose(g.sh[0, 0], [-1.0, 1.0, -1 + 2 * 128 / 255], atol=1e-6)
    assert g.opacities[0] > 0.99 and g.opacities[1] < 0.01
    book = np.linspace(-1.0, 1.0, 256)
    np.testing.assert_allclose(g.sh[0, 1:], 0.0 * g.sh[0, 1:] + book[0], atol=1e-6)  # palette entry 0: all zero bytes
    np.testing.assert_allclose(g.sh[1, 1:], book[[[255, 128, 0], [1, 2, 3], [4, 5, 6]]], atol=1e-6)


def test_lossless_webp_is_exact_even_under_zero_alpha():
    rgba = np.random.default_rng(0).integers(0, 256, size=(37 * 8, 4), dtype=np.uint8)
    rgba[::3, 3] = 0
    with Image.open(io.BytesIO(_webp(rgba, 37))) as image:
        back = np.asarray(image.convert("RGBA")).reshape(-1, 4)
    np.testing.assert_array_equal(back[: len(rgba)], rgba)


def test_codebook_is_nearest_entry():
    values = np.random.default_rng(1).normal(size=(3000, 3))
    book, labels = fit_codebook(values)
    assert np.all(np.diff(book) >= 0)
    nearest = np.argmin(np.abs(values.reshape(-1, 1) - book[None].astype(np.float64)), axis=1)
    np.testing.assert_allclose(np.abs(book[labels.ravel()] - values.ravel()),
                               np.abs(book[nearest] - values.ravel()), atol=1e-6)


def codebook_error_bound(book: np.ndarray, decoded: np.ndarray) -> np.ndarray:
    """Half the wider gap beside each decoded entry: a nearest-entry codebook errs by no more."""
    book = np.unique(np.asarray(book, dtype=np.float64))
    i = np.searchsorted(book, decoded.astype(np.float64).clip(book[0], book[-1]))
    i = np.clip(i, 0, len(book) - 1)
    left = book[i] - book[np.maximum(i - 1, 0)]
    right = book[np.minimum(i + 1, len(book) - 1)] - book[i]
    return np.maximum(left, right) / 2 + 1e-5


@pytest.mark.parametrize("degree", [0, 1, 3])
def test_round_trip_within_quantisation(tmp_path, degree):
    g = random_gaussians(n=700, degree=degree, normals=False, seed=degree)
    save_gaussians(tmp_path / "r.sog", g)
    meta = json.loads(zipfile.ZipFile(tmp_path / "r.sog").read("meta.json"))
    back = load_gaussians(tmp_path / "r.sog")
    assert len(back) == len(g) and back.sh_degree == degree
    span = np.array(meta["means"]["maxs"]) - np.array(meta["means"]["mins"])
    # 16 bits over the log-transformed range; the inverse transform stretches by exp(|v|)
    step = span / 65535 * np.exp(np.log1p(np.abs(g.means)))
    assert np.all(np.abs(back.means - g.means) <= 0.5 * step + 1e-6)
    assert np.all(np.abs(back.log_scales - g.log_scales) <= codebook_error_bound(meta["scales"]["codebook"],
                                                                                  back.log_scales))
    assert np.all(np.abs(back.sh[:, 0] - g.sh[:, 0]) <= codebook_error_bound(meta["sh0"]["codebook"], back.sh[:, 0]))
    keep = (g.opacities > 0.002) & (g.opacities < 0.998)
    assert np.abs(back.opacities - g.opacities)[keep].max() <= 0.5 / 255 + 1e-6
    dots = np.abs(np.sum(back.unit_quats * g.unit_quats, axis=1))
    assert dots.min() > 0.9999
    if degree:  # under 65,536 splats the palette is the splats themselves: only the codebook rounds
        assert np.all(np.abs(back.sh[:, 1:] - g.sh[:, 1:]) <= codebook_error_bound(meta["shN"]["codebook"],
                                                                                    back.sh[:, 1:]))


@pytest.mark.slow
def test_palette_above_65536_splats(tmp_path):
    g = random_gaussians(n=70_000, degree=1, normals=False)
    files = sog_files(g)
    meta = json.loads(files["meta.json"])
    assert meta["shN"]["count"] == 65536
    (tmp_path / "big").mkdir()
    for name, data in files.items():
        (tmp_path / "big" / name).write_bytes(data)
    back = load_gaussians(tmp_path / "big")
    err = np.abs(back.sh[:, 1:] - g.sh[:, 1:]).mean()
    assert err < 0.5 * np.abs(g.sh[:, 1:]).mean()


def assert_inner_codebook_error(book, decoded: np.ndarray, truth: np.ndarray) -> None:
    """Values decoded to an inner entry are their nearest entry (splat-transform's end entries are
    cluster means, not the data's extremes, so values beyond them are not bounded by a gap)."""
    inner = (decoded > min(book)) & (decoded < max(book))
    assert inner.mean() > 0.99
    assert np.all(np.abs(decoded - truth)[inner] <= codebook_error_bound(book, decoded[inner]))


@pytest.mark.parametrize("name", ["donut_4k.sog", "donut_4k_sog", "donut_4k_sog/meta.json"])
def test_splat_transform_fixture_matches_its_source(name):
    src, g = read_ply(FIXTURES / "donut_4k.ply"), load_gaussians(FIXTURES / name)
    meta = json.loads((FIXTURES / "donut_4k_sog" / "meta.json").read_text())
    assert len(g) == len(src) and g.sh_degree == 0
    dist, order = cKDTree(g.means).query(src.means)  # the writer reorders splats along a Morton curve
    assert len(np.unique(order)) == len(src)
    span = np.array(meta["means"]["maxs"]) - np.array(meta["means"]["mins"])
    # one 16-bit step (the writer truncates) of the log-transformed range, stretched by exp(|v|) = 1 + |p|
    assert np.all(np.abs(g.means[order] - src.means) <= span / 65535 * (1 + np.abs(src.means)) + 1e-7)
    g = g.subset(order)
    assert_inner_codebook_error(meta["scales"]["codebook"], g.log_scales, src.log_scales)
    # splat-transform's WebP encoder drops the colour of pixels whose alpha (the opacity byte) is 0:
    # those invisible splats' colours are lost; every other colour is its nearest codebook entry
    visible = np.floor(src.opacities * 255) > 0
    assert visible.mean() > 0.95
    assert_inner_codebook_error(meta["sh0"]["codebook"], g.sh[visible, 0], src.sh[visible, 0])
    assert np.abs(g.opacities - src.opacities).max() <= 1 / 255 + 1e-6  # splat-transform truncates to the byte
    assert np.abs(np.sum(g.unit_quats * src.unit_quats, axis=1)).min() > 0.9999


# ----------------------------------------------------------------------------- bad input
def bad(path: Path) -> str:
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(path)
    assert path.name in str(info.value)
    return str(info.value)


def rezip(tmp_path: Path, source: Path, change: dict, name: str = "bad.sog", method=zipfile.ZIP_STORED) -> Path:
    with zipfile.ZipFile(source) as z:
        files = {n: z.read(n) for n in z.namelist()}
    files.update(change)
    out = tmp_path / name
    with zipfile.ZipFile(out, "w", compression=method) as z:
        for n, data in files.items():
            if data is not None:
                z.writestr(n, data)
    return out


def meta_of(path: Path) -> dict:
    return json.loads(zipfile.ZipFile(path).read("meta.json"))


def test_bad_quaternion_tag_and_palette_label(tmp_path):
    assert "252..255" in bad(hand_sog(tmp_path, quat_alpha=17))
    assert "palette entry 300" in bad(hand_sog(tmp_path, label=300))


def test_count_beyond_the_textures(tmp_path):
    assert "fewer than" in bad(hand_sog(tmp_path, count=5))
    source = FIXTURES / "donut_4k.sog"
    meta = meta_of(source)
    meta["count"] = 10 ** 11
    assert "exceeds" in bad(rezip(tmp_path, source, {"meta.json": json.dumps(meta).encode()}))


def test_malformed_meta(tmp_path):
    source = FIXTURES / "donut_4k.sog"
    assert "not valid JSON" in bad(rezip(tmp_path, source, {"meta.json": b"{nope"}))
    meta = meta_of(source)
    for key, value, words in (("version", 1, "version 1"), ("count", "many", "count"),
                              ("means", {"files": ["means_l.webp"]}, "'means'")):
        changed = dict(meta, **{key: value})
        assert words in bad(rezip(tmp_path, source, {"meta.json": json.dumps(changed).encode()}))
    changed = json.loads(json.dumps(meta))
    changed["scales"]["codebook"] = changed["scales"]["codebook"][:10]
    assert "codebook" in bad(rezip(tmp_path, source, {"meta.json": json.dumps(changed).encode()}))
    changed = json.loads(json.dumps(meta))
    changed["quats"]["files"] = ["../../etc/passwd"]
    assert "plain file name" in bad(rezip(tmp_path, source, {"meta.json": json.dumps(changed).encode()}))


def test_missing_and_broken_members(tmp_path):
    source = FIXTURES / "donut_4k.sog"
    assert "no 'quats.webp'" in bad(rezip(tmp_path, source, {"quats.webp": None}))
    assert "not a valid WebP" in bad(rezip(tmp_path, source, {"quats.webp": b"RIFF0000WEBPjunk"}))
    (tmp_path / "x.sog").write_bytes(b"not a zip at all")
    assert "not a SOG zip" in bad(tmp_path / "x.sog")


def test_zip_bomb_member_is_not_inflated(tmp_path):
    source = FIXTURES / "donut_4k.sog"
    path = rezip(tmp_path, source, {"quats.webp": bytes(200_000_000)}, method=zipfile.ZIP_DEFLATED)
    assert path.stat().st_size < 2_000_000
    assert "too many" in bad(path)


def test_texture_bomb_is_not_decoded(tmp_path):
    big = Image.new("RGBA", (16000, 16000))
    data = io.BytesIO()
    big.save(data, "WEBP", lossless=True)
    path = rezip(tmp_path, hand_sog(tmp_path), {"quats.webp": data.getvalue()})
    assert "bomb" in bad(path)


def test_folder_without_files(tmp_path):
    (tmp_path / "sog").mkdir()
    (tmp_path / "sog" / "meta.json").write_bytes((FIXTURES / "donut_4k_sog" / "meta.json").read_bytes())
    assert "texture: cannot read 'means_l.webp': no such file" in bad(tmp_path / "sog" / "meta.json")
    for name in ("means_l.webp", "means_u.webp"):  # a link out of the folder is refused, not followed
        (tmp_path / "sog" / name).symlink_to(FIXTURES / "donut_4k_sog" / name)
    assert "lies outside the file's folder" in bad(tmp_path / "sog" / "meta.json")


SEED = (FIXTURES / "donut_4k.sog").read_bytes()


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_mutated_archives(tmp_path_factory, data):
    raw = bytearray(SEED)
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    path = tmp_path_factory.mktemp("fuzz") / "m.sog"
    path.write_bytes(bytes(raw[: data.draw(st.integers(0, len(raw)))]))
    try:
        g = load_gaussians(path)
    except DriveFormatError as exc:
        assert "m.sog" in str(exc)
        return
    assert len(g) > 0 and np.all(np.isfinite(g.means))


@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(["count", "means", "quats", "scales", "sh0", "shN", "version"]), meta=st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                         lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                        max_size=4), max_leaves=12))
def test_fuzz_meta_json(tmp_path_factory, key, meta):
    folder = tmp_path_factory.mktemp("fuzz")
    for name in ("means_l.webp", "means_u.webp", "quats.webp", "scales.webp", "sh0.webp"):
        (folder / name).write_bytes((FIXTURES / "donut_4k_sog" / name).read_bytes())
    base = json.loads((FIXTURES / "donut_4k_sog" / "meta.json").read_text())
    (folder / "meta.json").write_text(json.dumps(dict(base, **{key: meta}), default=str))
    try:
        load_gaussians(folder / "meta.json")
    except DriveFormatError as exc:
        assert "meta.json" in str(exc)

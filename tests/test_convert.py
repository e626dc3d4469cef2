"""`drive convert` between every format read and written, renders of every converted file and of
splat-transform's files against the source PLY (PSNR), and (slow) splat-transform reading what we
write and writing what we read."""

from __future__ import annotations

import importlib.util
import os
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from drive_core.cli import main
from drive_core.io import load_gaussians, read_ply, write_ply
from drive_core.io.spz import COLOR_SCALE
from test_io_ply import random_gaussians

FIXTURES = Path(__file__).parent / "fixtures" / "splat_transform"
SOURCE = FIXTURES / "donut_4k.ply"
#: splat-transform's GLB holds the PLY coordinates turned half a turn about z (its +Y-up frame).
PLY_TO_GLTF = np.diag([-1.0, -1.0, 1.0, 1.0])
WRITTEN = ("out.ply", "out.splat", "out.spz", "out.sog", "out.glb")


def convert(*args: str) -> int:
    return main(["convert", *map(str, args)])


@pytest.mark.parametrize("name", WRITTEN)
def test_convert_from_ply_then_info(tmp_path, name, capsys):
    assert convert(SOURCE, tmp_path / name) == 0
    assert f"wrote {tmp_path / name} (4,000 splats, SH degree 0)" in capsys.readouterr().out
    assert main(["info", str(tmp_path / name)]) == 0
    src, back = read_ply(SOURCE), load_gaussians(tmp_path / name)
    assert len(back) == len(src)
    assert np.abs(back.means - src.means).max() <= 0.5 / 4096 + 1e-7  # the coarsest: SPZ's 12 fraction bits


@pytest.mark.parametrize("source", ["donut_4k.v3.spz", "donut_4k.sog", "donut_4k_sog", "donut_4k.compressed.ply",
                                    "donut_4k.glb"])
@pytest.mark.parametrize("target", ["a.ply", "a.spz", "a.sog", "a.glb"])
def test_convert_between_every_pair(tmp_path, source, target):
    assert convert(FIXTURES / source, tmp_path / target) == 0
    first, back = load_gaussians(FIXTURES / source), load_gaussians(tmp_path / target)
    assert len(back) == len(first) == 4000
    assert np.abs(back.means - first.means).max() <= 1e-3 * np.ptp(first.means)


def test_convert_up_axis_turns_the_file_upright(tmp_path):
    g = random_gaussians(n=30, degree=1, normals=False)
    write_ply(tmp_path / "down.ply", g)
    assert convert(tmp_path / "down.ply", tmp_path / "up.glb", "--up=-Y") == 0
    back = load_gaussians(tmp_path / "up.glb")
    np.testing.assert_allclose(back.means, g.means * [1, -1, -1], atol=1e-6)


def test_convert_errors_are_one_line(tmp_path, capsys):
    assert convert(SOURCE, tmp_path / "out.obj") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot save as '.obj'" in err
    (tmp_path / "junk.spz").write_bytes(b"junk")
    assert convert(tmp_path / "junk.spz", tmp_path / "out.ply") == 2
    assert "junk.spz" in capsys.readouterr().err
    assert not (tmp_path / "out.ply").exists()


def test_spz_version_option(tmp_path):
    assert convert(SOURCE, tmp_path / "v2.spz", "--spz-version", "2") == 0
    import gzip

    assert gzip.decompress((tmp_path / "v2.spz").read_bytes())[4] == 2


# ----------------------------------------------------------------------------- renders
def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a[..., :3].astype(np.float64) - b[..., :3]) ** 2))
    return 10 * np.log10(1.0 / max(mse, 1e-20))


@pytest.fixture(scope="module")
def source_renders(gl_ctx):
    from drive_core.render.offscreen import render_images
    from drive_core.render.views import framed_camera

    src = read_ply(SOURCE)
    lo, hi = src.bounds()
    cameras = [framed_camera(lo, hi, yaw, 192, 192) for yaw in (0, 90, 180, 270)]
    return cameras, render_images(src, cameras, ctx=gl_ctx, sort="cpu")


RENDERED = {  # file -> the map from its coordinates back to the source PLY's
    "donut_4k.v3.spz": None, "donut_4k.sog": None, "donut_4k_sog": None, "donut_4k.compressed.ply": None,
    "donut_4k.glb": PLY_TO_GLTF, "ours.spz": None, "ours.sog": None, "ours.glb": None, "ours.compressed.ply": None,
}


@pytest.mark.gl
@pytest.mark.parametrize("name", sorted(RENDERED))
def test_renders_match_the_source(tmp_path, gl_ctx, source_renders, name):
    from drive_core.render.offscreen import render_images

    if name.startswith("ours"):
        assert convert(SOURCE, tmp_path / name) == 0
        path = tmp_path / name
    else:
        path = FIXTURES / name
    g = load_gaussians(path)
    if RENDERED[name] is not None:
        g = g.transformed(np.linalg.inv(RENDERED[name]))
    cameras, reference = source_renders
    images = render_images(g, cameras, ctx=gl_ctx, sort="cpu")
    worst = min(psnr(a, b) for a, b in zip(images, reference))
    assert worst >= 40.0, f"{name}: {worst:.1f} dB"


# ----------------------------------------------------------------------------- splat-transform
def splat_transform() -> list[str]:
    """The splat-transform command: $SPLAT_TRANSFORM, else `splat-transform` on the PATH."""
    if shutil.which("node") is None:
        pytest.skip("node is not installed")
    command = os.environ.get("SPLAT_TRANSFORM") or shutil.which("splat-transform")
    if not command:
        pytest.skip("splat-transform is not installed (npm install @playcanvas/splat-transform, or set "
                    "SPLAT_TRANSFORM to its command)")
    return shlex.split(command)


@pytest.mark.slow
@pytest.mark.parametrize("degree", [0, 3])
def test_splat_transform_reads_ours_and_we_read_its(tmp_path, degree):
    st = splat_transform()
    g = random_gaussians(n=3000, degree=degree, normals=False, seed=degree)
    # opacity bytes 1..254: Niantic's decoder turns 0 and 255 into infinite logits
    g = g.replace(sh=np.clip(g.sh, -0.99, 0.99), log_scales=np.clip(g.log_scales, -9.9, 5.9),
                  opacity_logits=np.clip(g.opacity_logits, -5.0, 5.0))
    write_ply(tmp_path / "src.ply", g)

    def run(*args) -> None:
        subprocess.run([*st, "-q", "-w", *map(str, args)], check=True, timeout=300, capture_output=True)

    spz_version = "4" if importlib.util.find_spec("zstandard") else "3"  # 4 (splat-transform's default) is zstd

    for name in ("ours.spz", "ours.sog", "ours.glb"):  # ours -> splat-transform -> PLY -> our reader
        assert convert(tmp_path / "src.ply", tmp_path / name) == 0
        if name == "ours.glb":
            continue  # splat-transform 2.7 reads no glTF
        run(tmp_path / name, tmp_path / f"{name}.ply")
        back = read_ply(tmp_path / f"{name}.ply")
        assert len(back) == len(g) and back.sh_degree == degree
        assert np.abs(back.means - g.means).max() < 1e-3
        assert np.abs(back.sh[:, 0] - g.sh[:, 0]).max() < 0.05
    for name in ("st.spz", "st.sog", "st.glb", "st.compressed.ply"):  # splat-transform -> our reader
        options = {"st.spz": ("--spz-version", spz_version), "st.sog": ("-g", "cpu")}.get(name, ())
        run(*options, tmp_path / "src.ply", tmp_path / name)
        back = load_gaussians(tmp_path / name)
        if name == "st.glb":
            back = back.transformed(np.linalg.inv(PLY_TO_GLTF))
        assert len(back) == len(g) and back.sh_degree == degree
        order = cKDTree(back.means).query(g.means)[1]  # SOG and compressed PLY writers reorder splats
        assert len(np.unique(order)) == len(g)
        back = back.subset(order)
        assert np.abs(back.means - g.means).max() < 1e-2
        assert np.abs(back.sh[:, 0] - g.sh[:, 0]).max() <= 0.5 / (COLOR_SCALE * 255) + 0.02


def test_compressed_ply_fixture_matches_its_source():
    from drive_core.io.ply import read_ply_elements, read_ply_header

    path = FIXTURES / "donut_4k.compressed.ply"
    data = path.read_bytes()
    chunks = read_ply_elements(data, read_ply_header(data, path), path)["chunk"]
    src, g = read_ply(SOURCE), load_gaussians(path)
    order = cKDTree(g.means).query(src.means)[1]  # the writer reorders splats
    assert len(np.unique(order)) == len(src)
    chunk = order // 256
    for key, decoded, truth in (("", g.means[order], src.means), ("scale_", g.log_scales[order], src.log_scales)):
        for axis, bits in zip("xyz", (11, 10, 11)):
            span = chunks[f"max_{key}{axis}"][chunk] - chunks[f"min_{key}{axis}"][chunk]
            c = "xyz".index(axis)
            assert np.all(np.abs(decoded[:, c] - truth[:, c]) <= span / ((1 << bits) - 1) + 1e-6)
    colour_span = np.stack([chunks[f"max_{c}"] - chunks[f"min_{c}"] for c in "rgb"], axis=1)[chunk]
    in_gamut = np.all((src.base_colors > 0) & (src.base_colors < 1), axis=1)
    assert np.all(np.abs(g.base_colors[order] - src.base_colors)[in_gamut] <= colour_span[in_gamut] / 255 + 1e-5)
    assert np.abs(g.opacities[order] - src.opacities).max() <= 1 / 255 + 1e-6
    assert np.abs(np.sum(g.unit_quats[order] * src.unit_quats, axis=1)).min() > 0.999

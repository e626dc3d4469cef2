"""`drive info / render / turntable` end to end, on generated and (when present) real files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from drive_core.cli import main
from drive_core.data.demo_character import build_demo_gaussians
from drive_core.io import save_gaussians
from drive_core.io.video import read_video_frames
from tests.conftest import shared_file


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "figure.ply"
    save_gaussians(path, build_demo_gaussians(n_splats=8000, seed=1))
    return path


def test_info_prints_counts_and_statistics(demo_file, capsys):
    assert main(["info", str(demo_file), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["count"] == 8000 and info["sh_degree"] == 0
    assert info["bounds_min"][1] == pytest.approx(0.0, abs=0.02)
    assert info["bounds_max"][1] == pytest.approx(1.6, abs=0.03)
    assert 0.9 < info["opacity"]["median"] < 1.0


@pytest.mark.gl
def test_render_front_and_back_views(demo_file, tmp_path):
    front, back = tmp_path / "front.png", tmp_path / "back.png"
    assert main(["render", str(demo_file), "-o", str(front), "--size", "160", "120"]) == 0
    assert main(["render", str(demo_file), "-o", str(back), "--view", "back", "--size", "160", "120"]) == 0
    a = np.asarray(Image.open(front)).astype(int)
    b = np.asarray(Image.open(back)).astype(int)
    assert a.shape == (120, 160, 3)
    covered = a.sum(axis=2) > 30
    assert 0.05 < covered.mean() < 0.6  # the figure is framed, not a speck and not the whole image
    rows, cols = np.nonzero(covered)
    assert abs(cols.mean() - 80) < 8  # horizontally centred
    # the face (skin) shows from the front; from the back the head is hair-coloured
    skin = np.array([245, 204, 176])
    head = slice(rows.min(), rows.min() + (rows.max() - rows.min()) // 6)
    skin_front = (np.abs(a[head] - skin).sum(axis=2) < 60).sum()
    skin_back = (np.abs(b[head] - skin).sum(axis=2) < 60).sum()
    assert skin_front > 3 * max(skin_back, 1)


@pytest.mark.gl
def test_render_transparent_png_has_alpha(demo_file, tmp_path):
    out = tmp_path / "t.png"
    assert main(["render", str(demo_file), "-o", str(out), "--size", "64", "64", "--transparent"]) == 0
    rgba = np.asarray(Image.open(out))
    assert rgba.shape == (64, 64, 4)
    assert rgba[0, 0, 3] == 0 and rgba[..., 3].max() == 255


@pytest.mark.gl
def test_turntable_writes_a_decodable_h264_video(demo_file, tmp_path):
    out = tmp_path / "spin.mp4"
    assert main(["turntable", str(demo_file), "-o", str(out), "--frames", "6", "--size", "96", "80"]) == 0
    frames = read_video_frames(out)
    assert len(frames) == 6 and frames[0].shape == (80, 96, 3)
    assert not np.array_equal(frames[0], frames[2])  # the camera moved
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no partial file left


def test_errors_are_one_line_with_exit_status_2(tmp_path, capsys):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n")
    assert main(["info", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "broken.ply" in err and "Traceback" not in err
    assert main(["render", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "x.png")]) == 2
    assert "missing.ply" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.gl
def test_unknown_view_is_a_clean_error(demo_file, tmp_path, capsys):
    assert main(["render", str(demo_file), "-o", str(tmp_path / "x.png"), "--view", "sideways"]) == 2
    assert "sideways" in capsys.readouterr().err


@pytest.mark.gl
@pytest.mark.parametrize("name", ["gshairlod_donut_fused.ply", "loadersgl_train-1000.ply"])
def test_real_files_render(name, tmp_path):
    path = shared_file("splats", name)
    out = tmp_path / "real.png"
    assert main(["render", str(path), "-o", str(out), "--size", "128", "128"]) == 0
    img = np.asarray(Image.open(out)).astype(int)
    assert (img.sum(axis=2) > 30).mean() > 0.01


def test_a_closed_pipe_ends_quietly(demo_file):
    """`drive info FILE | head`: the reader has gone before the output is written (its end of
    the pipe is closed first); no BrokenPipeError traceback, the exit status a pipe break gives."""
    import os
    import subprocess
    import sys

    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run([sys.executable, "-m", "drive_core.cli", "info", str(demo_file), "--json"],
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


def test_running_out_of_memory_is_one_line(monkeypatch, capsys, demo_file):
    from drive_core.commands import render

    def greedy(args):
        raise MemoryError

    monkeypatch.setattr(render, "cmd_info", greedy)
    assert main(["info", str(demo_file)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drive: error: out of memory") and err.count("\n") == 1

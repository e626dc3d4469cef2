"""Folders in one command (drive_core.workflows.batch through `drive convert DIR OUTDIR --to EXT`
and `drive rig DIR -o OUTDIR`): one output per file, report.json, a bad file failed and the rest
done, exit status 0/1/2, up-to-date files skipped, option changes and newer inputs redone,
spawned workers, a worker that dies."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from drive_core.cli import main
from drive_core.data.synthetic import generate_character
from drive_core.io import load_gaussians, save_gaussians
from drive_core.rig import read_rig
from drive_core.workflows.batch import REPORT_NAME, expand_inputs, is_batch_input, run_batch, threads_per_worker


def _folder(root: Path, count: int = 2, splats: int = 1500) -> Path:
    """root/in with `count` synthetic characters (c0.ply, ...) and one corrupt file (bad.spz)."""
    folder = root / "in"
    folder.mkdir()
    for seed in range(count):
        save_gaussians(folder / f"c{seed}.ply", generate_character(seed, n_splats=splats).gaussians)
    (folder / "bad.spz").write_bytes(b"this is not an SPZ file")
    (folder / "notes.txt").write_text("not an input")
    return folder


def _report(outdir: Path) -> dict:
    return json.loads((outdir / REPORT_NAME).read_text())


def _rows(outdir: Path) -> dict:
    return {Path(r["file"]).name: r for r in _report(outdir)["files"]}


def _age(path: Path, seconds: float) -> None:
    """Move `path`'s modification time `seconds` into the past."""
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns - int(seconds * 1e9)))


def test_convert_folder_one_failure_reported_and_the_rest_converted(tmp_path, capsys):
    folder, out = _folder(tmp_path), tmp_path / "out"
    assert main(["convert", str(folder), str(out), "--to", ".ply"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"1 of 3 files failed: see {out / REPORT_NAME}"
    rows = _rows(out)
    assert sorted(rows) == ["bad.spz", "c0.ply", "c1.ply"]  # notes.txt is not a splat file
    bad = rows["bad.spz"]
    assert bad["status"] == "failed" and "bad.spz" in bad["error"] and "\n" not in bad["error"]
    assert not (out / "bad.ply").exists()
    for name in ("c0", "c1"):
        row, source = rows[f"{name}.ply"], load_gaussians(folder / f"{name}.ply")
        written = load_gaussians(out / f"{name}.ply")
        assert row["status"] == "ok" and row["splats"] == len(source) == 1500 and row["seconds"] >= 0
        assert row["output"] == str(out / f"{name}.ply") and row["error"] is None
        assert np.array_equal(written.means, source.means)
    assert _report(out)["counts"] == {"ok": 2, "failed": 1, "skipped": 0}
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_rerun_skips_what_is_up_to_date_and_redoes_newer_inputs_and_other_options(tmp_path, capsys):
    folder, out = _folder(tmp_path), tmp_path / "out"
    (folder / "bad.spz").unlink()
    assert main(["convert", str(folder), str(out), "--to", ".spz"]) == 0
    first = _rows(out)
    assert main(["convert", str(folder), str(out), "--to", ".spz"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("2 files: 0 done, 2 skipped")
    again = _rows(out)
    assert {r["status"] for r in again.values()} == {"skipped"}
    assert again["c0.ply"]["splats"] == first["c0.ply"]["splats"]  # figures carried over
    # an input newer than its output is done again (the output is made older than the input)
    _age(out / "c1.spz", 60)
    before = (out / "c0.spz").stat().st_mtime_ns
    assert main(["convert", str(folder), str(out), "--to", ".spz"]) == 0
    rows = _rows(out)
    assert rows["c1.ply"]["status"] == "ok" and rows["c0.ply"]["status"] == "skipped"
    assert (out / "c0.spz").stat().st_mtime_ns == before
    # other options: everything again
    assert main(["convert", str(folder), str(out), "--to", ".spz", "--spz-version", "2"]) == 0
    assert {r["status"] for r in _rows(out).values()} == {"ok"}
    assert _report(out)["options"] == {"to": ".spz", "up": "+Y", "spz_version": 2}


def test_a_glob_picks_its_files_and_usage_errors_are_status_2(tmp_path, capsys):
    folder, out = _folder(tmp_path, count=3), tmp_path / "out"
    assert is_batch_input(str(folder / "c*.ply")) and not is_batch_input(str(folder / "c0.ply"))
    assert [p.name for p in expand_inputs(str(folder / "c[01].ply"), (".ply",))] == ["c0.ply", "c1.ply"]
    assert main(["convert", str(folder / "c[12].ply"), str(out), "--to", "splat"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["c1.splat", "c2.splat", REPORT_NAME]
    capsys.readouterr()
    save_gaussians(folder / "c0.spz", load_gaussians(folder / "c0.ply"))  # c0.ply and c0.spz: one output name
    usage = [["convert", str(folder), str(tmp_path / "o2")],  # no --to
             ["convert", str(folder), str(tmp_path / "o3"), "--to", ".obj"],
             ["convert", str(folder), str(tmp_path / "o4"), "--to", ".ply"],  # c0.ply and c0.spz clash
             ["convert", str(tmp_path / "nothing*.ply"), str(tmp_path / "o5"), "--to", ".ply"],
             ["rig", str(folder)],  # no -o
             ["rig", str(folder), "-o", str(folder / "c1.ply")],  # -o is a file
             ["rig", str(folder / "c1.ply"), "--workers", "2"]]
    for argv in usage:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("drive: error:") and "\n" not in err, argv


def test_workers_are_spawned_processes_with_a_share_of_the_cores(tmp_path):
    assert threads_per_worker(2, cores=16) == 8 and threads_per_worker(3, cores=2) == 1
    folder, out = _folder(tmp_path, count=3), tmp_path / "out"
    assert main(["convert", str(folder), str(out), "--to", ".ply", "--workers", "2"]) == 1
    rows = _rows(out)
    assert [rows[f"c{i}.ply"]["status"] for i in range(3)] == ["ok"] * 3 and rows["bad.spz"]["status"] == "failed"
    for i in range(3):
        assert np.array_equal(load_gaussians(out / f"c{i}.ply").means, load_gaussians(folder / f"c{i}.ply").means)


class CrashingJob:
    """A job whose process dies (no exception, no row) on files named crash*; records the pid."""

    command = "test"

    def options(self) -> dict:
        return {}

    def output_name(self, source: Path) -> str:
        return source.stem + ".txt"

    def setup(self, threads: int) -> None:
        return None

    def run(self, source: Path, output: Path) -> dict:
        if source.name.startswith("crash"):
            os._exit(3)
        output.write_text(str(os.getpid()))
        return {"pid": os.getpid()}


def test_a_worker_that_dies_fails_its_file_and_the_others_are_done(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    names = ["a.ply", "b.ply", "crash.ply", "d.ply", "e.ply"]
    for name in names:
        (folder / name).write_text("x")
    inputs, out = sorted(folder.iterdir()), tmp_path / "out"
    out.mkdir()
    result = run_batch(CrashingJob(), inputs, out, workers=2, progress=False)
    rows = {Path(r["file"]).name: r for r in result.report["files"]}
    assert rows["crash.ply"]["status"] == "failed" and "ended unexpectedly" in rows["crash.ply"]["error"]
    assert all(rows[n]["status"] == "ok" for n in names if n != "crash.ply")
    assert os.getpid() not in {rows[n]["pid"] for n in names if n != "crash.ply"}
    assert result.summary_line() == f"1 of 5 files failed: see {tmp_path / 'out' / REPORT_NAME}"


def test_rig_folder_rigs_each_file_reports_joints_and_resumes(tmp_path, capsys):
    folder, out = _folder(tmp_path), tmp_path / "out"
    assert main(["rig", str(folder), "-o", str(out), "--threads", "1"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == f"1 of 3 files failed: see {out / REPORT_NAME}"
    rows = _rows(out)
    for name in ("c0", "c1"):
        rig = read_rig(out / f"{name}.rig.json")
        assert rows[f"{name}.ply"]["status"] == "ok" and rows[f"{name}.ply"]["joints"] == len(rig.skeleton) > 25
        assert rig.source == f"{name}.ply" and len(rig.skin) == 1500
    assert rows["bad.spz"]["status"] == "failed" and rows["bad.spz"]["error"].startswith(str(folder / "bad.spz"))
    assert _report(out)["options"]["seed"] == 0
    (folder / "bad.spz").unlink()
    assert main(["rig", str(folder), "-o", str(out), "--threads", "1"]) == 0
    assert {r["status"] for r in _rows(out).values()} == {"skipped"}


@pytest.mark.slow
def test_rig_folder_in_workers_gives_the_rigs_of_one_file_runs(tmp_path):
    folder, out = _folder(tmp_path), tmp_path / "out"
    options = ["--seed", "3", "--density", "hair=0.3,cloth=0.7", "--steps", "2"]
    assert main(["rig", str(folder), "-o", str(out), "--workers", "2", *options]) == 1
    for name in ("c0", "c1"):
        single = tmp_path / f"{name}.rig.json"
        assert main(["rig", str(folder / f"{name}.ply"), "-o", str(single), *options]) == 0
        a, b = read_rig(out / f"{name}.rig.json"), read_rig(single)
        assert a.skeleton.names == b.skeleton.names
        assert np.array_equal(a.skeleton.positions, b.skeleton.positions)
        assert np.array_equal(a.skin.joint_weight, b.skin.joint_weight)
    assert _report(out)["options"]["density"] == {"hair": 0.3, "cloth": 0.7}

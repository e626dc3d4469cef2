"""Rig files against hostile headers, mixed pairs, kills mid-save, device files and the limits
every command shares: each is a one-line DriveFormatError naming the file, or a consistent rig."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from drive_core import cli
from drive_core.errors import DriveFormatError
from drive_core.io import load_gaussians
from drive_core.io.bvh import read_bvh
from drive_core.npz import read_npz
from drive_core.rig import MAX_JOINTS, Rig, SkinWeights, read_rig, write_rig
from drive_core.skeleton import Skeleton

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "assets" / "demo" / "demo_character.ply"


def small_rig(n_points: int = 50, shift: float = 0.0) -> Rig:
    skeleton = Skeleton(("hips", "spine", "head"), np.array([-1, 0, 1], np.int32),
                        np.array([[0, 1, 0], [0, 1.2, 0], [0, 1.5 + shift, 0]], float), ("body",) * 3)
    index = np.zeros((n_points, 4), np.int32)
    index[:, 0] = np.arange(n_points) % 3
    weight = np.zeros((n_points, 4), np.float32)
    weight[:, 0] = 1
    return Rig(skeleton, SkinWeights(np.random.default_rng(0).normal(size=(n_points, 3)), index, weight))


def npy_member(header: dict, body: bytes) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(out, header)
    return out.getvalue() + body


# ------------------------------------------------------------------ npz headers
def test_a_header_claiming_a_huge_array_is_refused_before_allocating(tmp_path):
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("points.npy", npy_member({"descr": "<f4", "fortran_order": False, "shape": (10**11, 4)},
                                            b"\0" * 4000))
    with pytest.raises(DriveFormatError, match=r"huge.npz: array 'points': header declares shape \(100000000000, 4\)"):
        read_npz(path, ("points",))


def test_a_member_claiming_more_than_deflate_can_expand_to_is_refused(tmp_path):
    path = tmp_path / "bomb.npz"
    member = npy_member({"descr": "<f4", "fortran_order": False, "shape": (10,)}, b"\0" * 40)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("points.npy", member)
    data = bytearray(path.read_bytes())
    # the central directory's uncompressed size of the member: claim 4 GB
    central = data.rindex(b"PK\x01\x02")
    data[central + 24:central + 28] = (0xFFFF0000).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(DriveFormatError, match="bomb.npz"):
        read_npz(path, ("points",))


def test_random_bytes_and_object_arrays_are_named_as_what_they_are(tmp_path):
    (tmp_path / "noise.npz").write_bytes(np.random.default_rng(1).bytes(300))
    with pytest.raises(DriveFormatError, match="noise.npz: not an .npz file"):
        read_npz(tmp_path / "noise.npz", ("points",))
    np.savez(tmp_path / "objects.npz", points=np.array([{"a": 1}], dtype=object))
    with pytest.raises(DriveFormatError, match="objects.npz: array 'points' holds pickled"):
        read_npz(tmp_path / "objects.npz", ("points",))
    np.savez(tmp_path / "fine.npz", points=np.arange(12, dtype=np.float32).reshape(4, 3))
    np.testing.assert_array_equal(read_npz(tmp_path / "fine.npz", ("points",))["points"],
                                  np.arange(12, dtype=np.float32).reshape(4, 3))


def test_a_skin_with_a_lying_header_fails_naming_the_skin_file(tmp_path):
    path = tmp_path / "r.rig.json"
    write_rig(path, small_rig())
    doc = json.loads(path.read_text())
    doc.pop("skin_sha256")  # a file from before digests, or hand-edited
    path.write_text(json.dumps(doc))
    with zipfile.ZipFile(tmp_path / "r.rig.npz", "w") as z:
        z.writestr("points.npy", npy_member({"descr": "<f4", "fortran_order": False, "shape": (10**11, 3)}, b""))
    with pytest.raises(DriveFormatError, match="r.rig.npz: array 'points'"):
        read_rig(path)


# ------------------------------------------------------------------ pairs
def test_a_json_and_an_npz_from_two_saves_never_pass_as_one_rig(tmp_path):
    path = tmp_path / "r.rig.json"
    write_rig(path, small_rig(50))
    old_json = path.read_text()
    write_rig(path, small_rig(80, shift=0.1))
    back = read_rig(path)
    assert len(back.skin) == 80 and back.skeleton.positions[2, 1] == pytest.approx(1.6)
    path.write_text(old_json)  # a save killed between its two renames
    with pytest.raises(DriveFormatError, match="r.rig.npz: does not belong to r.rig.json"):
        read_rig(path)


WRITER = """
import signal, sys, numpy as np
sys.path.insert(0, {root!r}); sys.path.insert(0, {tests!r})
from drive_core.atomic import exit_on_sigterm
from drive_core.rig import write_rig
from test_rig_file_safety import small_rig
exit_on_sigterm()
# as in a terminal's foreground: a shell starts background jobs with SIGINT ignored, and so would
# this child be when the tests run in one
signal.signal(signal.SIGINT, signal.default_int_handler)
rigs = [small_rig(200_000, 0.0), small_rig(150_000, 0.1)]
print("ready", flush=True)
i = 0
while True:
    write_rig({path!r}, rigs[i % 2]); i += 1
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_killed_saves_leave_a_whole_rig_or_a_refused_pair_and_no_temporary_files(tmp_path, sig):
    path = tmp_path / "r.rig.json"
    script = WRITER.format(root=str(ROOT), tests=str(ROOT / "tests"), path=str(path))
    rng = np.random.default_rng(int(sig))
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE)
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(float(rng.uniform(0.2, 1.2)))
        proc.send_signal(sig)
        proc.wait(timeout=30)
        if path.exists():
            try:
                rig = read_rig(path)
            except DriveFormatError as exc:
                assert "does not belong" in str(exc)
            else:
                assert len(rig.skin) == (200_000 if rig.skeleton.positions[2, 1] < 1.55 else 150_000)
        if sig != signal.SIGKILL:  # SIGKILL runs no clean-up; the others must
            assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


# ------------------------------------------------------------------ shared limits
def rig_json(path: Path, positions, parents) -> Path:
    joints = [{"name": f"j{i}", "parent": int(p), "position": [float(v) for v in pos], "group": "body"}
              for i, (pos, p) in enumerate(zip(positions, parents))]
    path.write_text(json.dumps({"format": "drive-rig", "version": 1, "joints": joints}))
    return path


@pytest.mark.parametrize("case,message", [
    ("two roots", "2 root joints"),
    ("one point", "all lie within"),
    ("too many", f"at most {MAX_JOINTS}"),
])
def test_rigs_every_command_refuses(tmp_path, case, message):
    if case == "two roots":
        path = rig_json(tmp_path / "bad.rig.json", [[0, 1, 0], [0, 2, 0], [1, 1, 0]], [-1, 0, -1])
    elif case == "one point":
        path = rig_json(tmp_path / "bad.rig.json", [[0, 1, 0]] * 4, [-1, 0, 1, 2])
    else:
        n = MAX_JOINTS + 1
        path = rig_json(tmp_path / "bad.rig.json", np.c_[np.zeros(n), np.arange(n) * 1e-3, np.zeros(n)],
                        np.arange(n) - 1)
    with pytest.raises(DriveFormatError, match=message) as caught:
        read_rig(path)
    assert "bad.rig.json" in str(caught.value)


@pytest.mark.parametrize("argv", [
    ["export", "glb", str(DEMO), "--rig", "{rig}", "-o", "{out}/x.glb"],
    ["animate", str(DEMO), "--rig", "{rig}", "--motion", str(ROOT / "assets" / "motions" / "walk.bvh"),
     "-o", "{out}/x.mp4"],
    ["skin", str(DEMO), "--skeleton", "{rig}", "-o", "{out}/x.rig.json"],
])
def test_commands_give_the_same_one_line_error_naming_the_rig(tmp_path, capsys, argv):
    rig = rig_json(tmp_path / "two_roots.rig.json", [[0, 1, 0], [0, 2, 0], [1, 1, 0]], [-1, 0, -1])
    status = cli.main([a.format(rig=rig, out=tmp_path) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert err[0] == f"drive: error: {rig}: the rig has 2 root joints (j0, j2); it needs exactly one"
    assert not list(tmp_path.glob("x.*"))


# ------------------------------------------------------------------ device files and odd frame times
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_device_files_behind_a_path_are_refused_not_read_forever(tmp_path, device):
    if not os.path.exists(device):
        pytest.skip(f"{device} is absent")
    for name, reader in [("x.ply", load_gaussians), ("x.bvh", read_bvh), ("x.rig.json", read_rig)]:
        (tmp_path / name).symlink_to(device)
        with pytest.raises(DriveFormatError, match=f"{name}: not a regular file"):
            reader(tmp_path / name)
    write_rig(tmp_path / "s.rig.json", small_rig())
    (tmp_path / "s.rig.npz").unlink()
    (tmp_path / "s.rig.npz").symlink_to(device)
    with pytest.raises(DriveFormatError, match="s.rig.json: skin: 's.rig.npz' (lies outside|is not a regular file)"):
        read_rig(tmp_path / "s.rig.json")


def test_a_skin_name_no_file_system_takes_is_one_line(tmp_path):
    write_rig(tmp_path / "r.rig.json", small_rig())
    doc = json.loads((tmp_path / "r.rig.json").read_text())
    (tmp_path / "r.rig.json").write_text(json.dumps({**doc, "skin": "x" * 5000 + ".npz"}))
    with pytest.raises(DriveFormatError, match='r.rig.json: "skin" is not a usable file name'):
        read_rig(tmp_path / "r.rig.json")


def test_a_frame_time_no_clip_has_is_refused_with_the_line(tmp_path):
    text = (ROOT / "assets" / "motions" / "walk.bvh").read_text()
    start = text.index("Frame Time:")
    end = text.index("\n", start)
    (tmp_path / "tiny.bvh").write_text(text[:start] + "Frame Time: 1e-300" + text[end:])
    with pytest.raises(DriveFormatError, match=r"tiny.bvh: line \d+: frame time '1e-300' s is outside"):
        read_bvh(tmp_path / "tiny.bvh")


# ------------------------------------------------------------------ warnings
def test_warnings_are_one_line_and_library_ones_only_when_verbose(capsys):
    own = str(ROOT / "drive_core" / "io" / "bvh.py")
    quiet, verbose = cli._one_line_warnings(False), cli._one_line_warnings(True)
    quiet("walk.bvh: ignoring 2 row(s)\nafter the frames", UserWarning, own, 10)
    quiet("overflow encountered in exp", RuntimeWarning, np.__file__, 20)
    assert capsys.readouterr().err == "drive: warning: walk.bvh: ignoring 2 row(s) after the frames\n"
    verbose("overflow encountered in exp", RuntimeWarning, np.__file__, 20)
    assert capsys.readouterr().err == "drive: warning: overflow encountered in exp (RuntimeWarning, __init__.py:20)\n"

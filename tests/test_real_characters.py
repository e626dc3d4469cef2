"""The real-character manifest and fetcher, against a tiny git repository made here (and a fake web)."""

from __future__ import annotations

import hashlib
import io
import json
import subprocess
import urllib.error
from pathlib import Path

import pytest

from drive_core.cli import main
from drive_core.data import real_characters as rc
from drive_core.errors import DriveFormatError, DriveValueError

HERO = b"glTF" + bytes(range(256)) * 4
ROBOT_BIN = b"\x00\x01" * 100
ROBOT = json.dumps({"asset": {"version": "2.0"}, "buffers": [{"uri": "robot%20parts.bin", "byteLength": 200}],
                    "images": [{"uri": "data:image/png;base64,AAAA"}]}).encode()
POINTER = b"version https://git-lfs.github.com/spec/v1\noid sha256:" + b"0" * 64 + b"\nsize 1036\n"
HEADER = list(rc.REQUIRED_COLUMNS) + ["notes"]


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def make_mirror(root: Path) -> str:
    """A git repository acme/chars under `root` (as OWNER+NAME/repo/.git); returns its commit."""
    repo = root / "acme+chars" / "repo"
    (repo / "models").mkdir(parents=True)
    for name, data in (("hero.glb", HERO), ("robot one.gltf", ROBOT), ("robot parts.bin", ROBOT_BIN),
                       ("lfs.glb", POINTER)):
        (repo / "models" / name).write_bytes(data)
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.com"]
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(git + ["add", "models"], check=True)
    subprocess.run(git + ["commit", "-q", "-m", "characters"], check=True)
    return subprocess.run(git + ["rev-parse", "HEAD"], check=True, capture_output=True, text=True).stdout.strip()


def row(identity, split, path, data, commit, fmt="glb", digest=None) -> list[str]:
    return [identity, split, "stylised", "acme/chars", path, commit, str(len(data)), digest or sha(data), fmt,
            "CC0", "CC0-1.0", ""]


def write_manifest(path: Path, rows: list[list[str]]) -> Path:
    path.write_text("\n".join("\t".join(r) for r in [HEADER] + rows) + "\n")
    return path


def no_web(url):
    raise AssertionError(f"fetched {url} from the web")


@pytest.fixture
def setup(tmp_path):
    """(manifest, mirrors folder, commit): hero and robot rows are right, the third has a wrong sha256."""
    mirrors = tmp_path / "mirrors"
    commit = make_mirror(mirrors)
    manifest = write_manifest(tmp_path / "m.tsv", [
        row("valid:HERO_1", "train", "models/hero.glb", HERO, commit),
        row("robot", "val", "models/robot one.gltf", ROBOT, commit, fmt="gltf"),
        row("broken", "test", "models/hero.glb", HERO, commit, digest="ab" * 32)])
    return manifest, mirrors, commit


def test_fetch_from_mirror_writes_verified_files_and_index(setup, tmp_path, capsys):
    manifest, mirrors, _ = setup
    out = tmp_path / "out"
    status = main(["dataset", "fetch-real", "--manifest", str(manifest), "--out", str(out), "--mirrors", str(mirrors)])
    assert status == 1  # one failed row
    hero = out / "train/stylised/valid_HERO_1/hero.glb"
    assert hero.read_bytes() == HERO
    assert (out / "val/stylised/robot/robot one.gltf").read_bytes() == ROBOT
    assert (out / "val/stylised/robot/robot parts.bin").read_bytes() == ROBOT_BIN
    assert not [p for p in (out / "test").rglob("*") if p.is_file()]  # the bad row's file was not kept
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]  # no temporary files left
    index = json.loads((out / "index.json").read_text())
    assert [e["status"] for e in index["rows"]] == ["written", "written", "failed"]
    assert [e["origin"] for e in index["rows"]] == ["mirror"] * 3
    assert index["rows"][0]["file"] == "train/stylised/valid_HERO_1/hero.glb"
    assert index["rows"][1]["resources"] == ["val/stylised/robot/robot parts.bin"]
    assert "sha256" in index["rows"][2]["error"] and index["counts"]["failed"] == 1
    report = capsys.readouterr().out
    assert "2 written" in report and "1 failed" in report and "failed line 4" in report


def test_second_fetch_writes_nothing_new(setup, tmp_path):
    manifest, mirrors, _ = setup
    out = tmp_path / "out"
    rc.fetch(manifest, out, mirrors=mirrors, progress=False, opener=no_web)
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "index.json"}
    index = rc.fetch(manifest, out, mirrors=mirrors, progress=False, opener=no_web)
    after = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "index.json"}
    assert after == before
    assert [e["status"] for e in index["rows"]] == ["present", "present", "failed"]


def test_missing_resource_is_fetched_again(setup, tmp_path):
    manifest, mirrors, _ = setup
    out = tmp_path / "out"
    rc.fetch(manifest, out, mirrors=mirrors, progress=False)
    (out / "val/stylised/robot/robot parts.bin").unlink()
    index = rc.fetch(manifest, out, mirrors=mirrors, progress=False)
    assert index["rows"][1]["status"] == "written"
    assert (out / "val/stylised/robot/robot parts.bin").read_bytes() == ROBOT_BIN


def test_formats_select_rows_and_reject_unknown_names(setup, tmp_path):
    manifest, mirrors, _ = setup
    index = rc.fetch(manifest, tmp_path / "out", mirrors=mirrors, formats=["gltf"], progress=False)
    assert [e["status"] for e in index["rows"]] == ["skipped", "written", "skipped"]
    with pytest.raises(DriveValueError, match="fbx match no row"):
        rc.fetch(manifest, tmp_path / "out", mirrors=mirrors, formats=["fbx"], progress=False)


def test_lfs_pointer_in_mirror_is_a_row_failure(tmp_path):
    mirrors = tmp_path / "mirrors"
    commit = make_mirror(mirrors)
    manifest = write_manifest(tmp_path / "m.tsv", [row("lfs", "train", "models/lfs.glb", HERO, commit)])
    index = rc.fetch(manifest, tmp_path / "out", mirrors=mirrors, progress=False)
    assert index["rows"][0]["status"] == "failed" and "LFS pointer" in index["rows"][0]["error"]


def test_unknown_commit_in_mirror_is_a_row_failure(tmp_path):
    mirrors = tmp_path / "mirrors"
    make_mirror(mirrors)
    manifest = write_manifest(tmp_path / "m.tsv", [row("hero", "train", "models/hero.glb", HERO, "1" * 40)])
    index = rc.fetch(manifest, tmp_path / "out", mirrors=mirrors, progress=False)
    assert index["rows"][0]["status"] == "failed" and "git cat-file" in index["rows"][0]["error"]


class FakeWeb:
    """An opener serving `pages` (url -> bytes); other URLs answer HTTP 404."""

    def __init__(self, pages: dict[str, bytes]):
        self.pages, self.asked = pages, []

    def __call__(self, url: str):
        self.asked.append(url)
        if url not in self.pages:
            raise urllib.error.HTTPError(url, 404, "Not Found", {}, None)
        return io.BytesIO(self.pages[url])


def test_web_fetch_with_lfs_retry_and_http_error(tmp_path, monkeypatch):
    commit = "c" * 40
    manifest = write_manifest(tmp_path / "m.tsv", [
        row("hero", "train", "models/hero.glb", HERO, commit),
        row("robot", "val", "models/robot one.gltf", ROBOT, commit, fmt="gltf"),
        row("gone", "test", "models/gone.glb", HERO, commit)])
    raw = f"https://raw.githubusercontent.com/acme/chars/{commit}/models/"
    media = f"https://media.githubusercontent.com/media/acme/chars/{commit}/models/"
    web = FakeWeb({raw + "hero.glb": POINTER, media + "hero.glb": HERO, raw + "robot%20one.gltf": ROBOT,
                   raw + "robot%20parts.bin": ROBOT_BIN})
    monkeypatch.setattr(rc, "_urlopen", web)  # the default opener, as `drive dataset fetch-real` uses it
    index = rc.fetch(manifest, tmp_path / "out", mirrors=None, progress=False, opener=rc._urlopen)
    assert [e["status"] for e in index["rows"]] == ["written", "written", "failed"]
    assert [e["origin"] for e in index["rows"]] == ["web"] * 3
    assert (tmp_path / "out/train/stylised/hero/hero.glb").read_bytes() == HERO
    assert (tmp_path / "out/val/stylised/robot/robot parts.bin").read_bytes() == ROBOT_BIN
    assert "HTTP 404" in index["rows"][2]["error"]
    assert web.asked[:2] == [raw + "hero.glb", media + "hero.glb"]


@pytest.mark.parametrize("column, value, problem", [
    ("sha256", "abc", "line 3: bad sha256 'abc' (want 64 lowercase hex digits)"),
    ("split", "dev", "line 3: bad split 'dev' (want train, val or test)"),
    ("bytes", "12kB", "line 3: bad bytes '12kB'"),
    ("commit", "HEAD", "line 3: bad commit 'HEAD'"),
    ("path_in_repo", "../x.glb", "line 3: bad path_in_repo '../x.glb'"),
    ("repo", "acme", "line 3: bad repo 'acme'"),
])
def test_bad_row_is_one_line_naming_file_and_line(tmp_path, column, value, problem):
    good = row("hero", "train", "models/hero.glb", HERO, "c" * 40)
    bad = row("other", "train", "models/other.glb", HERO, "c" * 40)
    bad[HEADER.index(column)] = value
    manifest = write_manifest(tmp_path / "m.tsv", [good, bad])
    with pytest.raises(DriveFormatError) as err:
        rc.read_manifest(manifest)
    message = str(err.value)
    assert message.startswith(f"{manifest}: {problem}") and "\n" not in message


def test_manifest_structure_errors(tmp_path):
    good = row("hero", "train", "models/hero.glb", HERO, "c" * 40)
    with pytest.raises(DriveFormatError, match=r"line 2: 11 fields, the header has 12"):
        rc.read_manifest(write_manifest(tmp_path / "a.tsv", [good[:-1]]))
    with pytest.raises(DriveFormatError, match=r"line 3: writes train/stylised/hero/hero.glb, as line 2 does"):
        rc.read_manifest(write_manifest(tmp_path / "b.tsv", [good, good]))
    other = row("hero:1", "train", "models/a.glb", HERO, "c" * 40)
    with pytest.raises(DriveFormatError, match=r"line 3: identity 'hero:1' shares folder 'hero_1' with line 2"):
        rc.read_manifest(write_manifest(tmp_path / "d.tsv", [row("hero_1", "train", "models/b.glb", HERO, "c" * 40),
                                                             other]))
    (tmp_path / "c.tsv").write_text("identity\tsplit\n")
    with pytest.raises(DriveFormatError, match=r"c.tsv: line 1: missing column\(s\) category, repo"):
        rc.read_manifest(tmp_path / "c.tsv")
    with pytest.raises(DriveFormatError, match="no such manifest"):
        rc.read_manifest(tmp_path / "absent.tsv")

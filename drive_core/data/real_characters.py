"""The real-character set: a TSV manifest of rigged files pinned to git commits, fetched into a
local folder from git mirrors or the web, each file checked against the manifest's size and sha256.

Layout written under the output folder `OUT` (paths in `OUT/index.json` are relative to it):

    OUT/<split>/<category>/<identity>/<basename of path_in_repo>
    OUT/index.json

`<identity>` is the manifest's identity with the characters Windows forbids in file names
(`<>:"/\\|?*`, control characters) replaced by `_`; several rows of one identity (outfits of one
person) share its folder. A `.gltf` row's external buffers and images (relative URIs) are fetched
from the same commit and written beside it, at the same relative paths, so the file loads as is.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import posixpath
import re
import subprocess
import urllib.error
import urllib.parse
import urllib.request
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Callable, Iterable, Iterator

from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.atomic import atomic_output, write_atomic
from drive_core.progress import Progress

#: Columns every manifest must have (others, such as `joints` and `notes`, are carried but not used).
REQUIRED_COLUMNS = ("identity", "split", "category", "repo", "path_in_repo", "commit", "bytes", "sha256",
                    "format", "license_class", "license")
SPLITS = ("train", "val", "test")
RAW_URL = "https://raw.githubusercontent.com/{repo}/{commit}/{path}"
MEDIA_URL = "https://media.githubusercontent.com/media/{repo}/{commit}/{path}"
LFS_POINTER_PREFIX = b"version https://git-lfs.github.com/spec/v1"
CHUNK = 1 << 20

_REPO = re.compile(r"[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+")
_HEX40 = re.compile(r"[0-9a-f]{40}")
_HEX64 = re.compile(r"[0-9a-f]{64}")
_TOKEN = re.compile(r"[a-z0-9]+")
_UNSAFE = re.compile(r'[<>:"/\\|?*\x00-\x1f]')

Opener = Callable[[str], object]


class LfsPointerError(DriveError):
    """A fetched file is a Git LFS pointer (a few hundred bytes of text), not the file itself."""


@dataclass(frozen=True)
class RealCharacter:
    """One manifest row. `line` is its 1-based line in the manifest; `bytes` and `sha256` are the
    expected size and lowercase hex digest of the file at `repo@commit:path_in_repo`."""

    line: int
    identity: str
    split: str
    category: str
    repo: str
    path_in_repo: str
    commit: str
    bytes: int
    sha256: str
    format: str
    license_class: str
    license: str

    @property
    def extension(self) -> str:
        """The file name's extension, lowercase, without the dot (`glb`, `vrm`, ...)."""
        return PurePosixPath(self.path_in_repo).suffix.lower().lstrip(".")

    @property
    def folder(self) -> PurePosixPath:
        """`<split>/<category>/<identity>`: the row's folder relative to the output folder."""
        return PurePosixPath(self.split, self.category, safe_name(self.identity))

    @property
    def destination(self) -> PurePosixPath:
        """The row's file relative to the output folder."""
        return self.folder / safe_name(PurePosixPath(self.path_in_repo).name)

    @property
    def key(self) -> str:
        """`repo@commit:path_in_repo`, the row's source."""
        return f"{self.repo}@{self.commit}:{self.path_in_repo}"


def safe_name(name: str) -> str:
    """`name` with characters that are not allowed in Windows file names replaced by `_`."""
    return _UNSAFE.sub("_", name)


# ---------------------------------------------------------------- manifest


def read_manifest(path: str | os.PathLike) -> list[RealCharacter]:
    """Parse and validate a manifest TSV. Raises DriveFormatError naming the file and line of the
    first bad row (missing column, bad hash, unknown split, two rows writing one file...)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DriveFormatError(path, "no such manifest") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DriveFormatError(path, f"cannot read: {exc}") from None
    lines = list(csv.reader(text.splitlines(), delimiter="\t", quoting=csv.QUOTE_NONE))
    if not lines:
        raise DriveFormatError(path, "empty manifest")
    header = lines[0]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DriveFormatError(path, f"line 1: missing column(s) {', '.join(missing)}")
    rows = [_parse_row(path, n, header, fields) for n, fields in enumerate(lines[1:], start=2) if fields]
    _check_unique(path, rows)
    return rows


def _parse_row(path: Path, line: int, header: list[str], fields: list[str]) -> RealCharacter:
    """One data line (`fields`, split on tabs) as a RealCharacter, or DriveFormatError."""
    def bad(problem: str) -> DriveFormatError:
        return DriveFormatError(path, f"line {line}: {problem}")

    if len(fields) != len(header):
        raise bad(f"{len(fields)} fields, the header has {len(header)}")
    v = dict(zip(header, fields))
    checks = (("identity", lambda s: s.strip() == s and safe_name(s) not in ("", ".", ".."), "a non-empty name"),
              ("split", lambda s: s in SPLITS, "train, val or test"),
              ("category", lambda s: _TOKEN.fullmatch(s), "a lowercase word"),
              ("repo", lambda s: _REPO.fullmatch(s), "OWNER/NAME"),
              ("path_in_repo", _is_relative_path, "a relative path inside the repository"),
              ("commit", lambda s: _HEX40.fullmatch(s), "40 lowercase hex digits"),
              ("bytes", lambda s: s.isdigit() and int(s) > 0, "a positive integer"),
              ("sha256", lambda s: _HEX64.fullmatch(s), "64 lowercase hex digits"),
              ("format", lambda s: _TOKEN.fullmatch(s), "a lowercase word such as glb"))
    for column, ok, want in checks:
        if not ok(v[column]):
            raise bad(f"bad {column} {v[column][:80]!r} (want {want})")
    return RealCharacter(line=line, identity=v["identity"], split=v["split"], category=v["category"],
                         repo=v["repo"], path_in_repo=v["path_in_repo"], commit=v["commit"], bytes=int(v["bytes"]),
                         sha256=v["sha256"], format=v["format"], license_class=v["license_class"],
                         license=v["license"])


def _is_relative_path(s: str) -> bool:
    """True for a POSIX path with no empty, `.` or `..` part and no leading `/`."""
    parts = s.split("/")
    return bool(s) and all(p not in ("", ".", "..") for p in parts)


def _check_unique(path: Path, rows: list[RealCharacter]) -> None:
    """DriveFormatError when two rows would write one file, or two identities one folder (compared
    case-insensitively, as on macOS and Windows)."""
    files: dict[str, int] = {}
    folders: dict[str, tuple[str, int]] = {}
    for row in rows:
        name = safe_name(row.identity).lower()
        if name in folders and folders[name][0] != row.identity:
            raise DriveFormatError(path, f"line {row.line}: identity {row.identity!r} shares folder {name!r} "
                                         f"with line {folders[name][1]}")
        folders.setdefault(name, (row.identity, row.line))
        dest = str(row.destination).lower()
        if dest in files:
            raise DriveFormatError(path, f"line {row.line}: writes {row.destination}, as line {files[dest]} does")
        files[dest] = row.line


def select_formats(rows: list[RealCharacter], formats: Iterable[str] | None) -> list[RealCharacter]:
    """The rows whose `format` or file extension is in `formats` (all rows for None). A name that
    matches no row raises DriveValueError (a typo would otherwise silently fetch nothing)."""
    if formats is None:
        return list(rows)
    wanted = {f.strip().lower().lstrip(".") for f in formats if f.strip()}
    known = {r.format for r in rows} | {r.extension for r in rows}
    unknown = sorted(wanted - known)
    if unknown:
        raise DriveValueError(f"formats {', '.join(unknown)} match no row (the manifest has "
                              f"{', '.join(sorted(known))})")
    return [r for r in rows if r.format in wanted or r.extension in wanted]


# ---------------------------------------------------------------- sources


def find_mirror(mirrors: str | os.PathLike | None, repo: str) -> Path | None:
    """The git directory of `repo` (OWNER/NAME) under `mirrors`, or None. Looked for at
    `OWNER+NAME` or `OWNER/NAME`, each as a git directory itself or holding `repo/.git`, `repo`
    or `.git`."""
    if mirrors is None:
        return None
    owner, name = repo.split("/")
    for base in (Path(mirrors, f"{owner}+{name}"), Path(mirrors, owner, name), Path(mirrors, owner, f"{name}.git")):
        for candidate in (base / "repo" / ".git", base / "repo", base / ".git", base):
            if (candidate / "HEAD").is_file() and (candidate / "objects").is_dir():
                return candidate
    return None


def _git_chunks(gitdir: Path, commit: str, path: str) -> Iterator[bytes]:
    """The raw bytes of `commit:path` in `gitdir` (`git cat-file blob`, no shell), in chunks.
    Raises DriveError when git fails (unknown commit or path, not a repository)."""
    cmd = ["git", f"--git-dir={gitdir}", "cat-file", "blob", f"{commit}:{path}"]
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    except OSError as exc:
        raise DriveError(f"cannot run git: {exc.strerror or exc}") from None
    try:
        while chunk := proc.stdout.read(CHUNK):
            yield chunk
        message = proc.stderr.read().decode(errors="replace").strip().splitlines()
        if proc.wait() != 0:
            raise DriveError(f"{gitdir}: git cat-file {commit}:{path}: "
                             f"{message[-1] if message else f'exit status {proc.returncode}'}")
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def _urlopen(url: str):
    """The default opener: urllib with a 60 s timeout."""
    return urllib.request.urlopen(urllib.request.Request(url, headers={"User-Agent": "drive-studio"}), timeout=60)


def _web_chunks(url: str, opener: Opener) -> Iterator[bytes]:
    """The body of `url` fetched with `opener` (url -> a response with .read(n)), in chunks;
    network and HTTP errors become DriveError."""
    try:
        with opener(url) as response:
            while chunk := response.read(CHUNK):
                yield chunk
    except urllib.error.HTTPError as exc:
        raise DriveError(f"{url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise DriveError(f"{url}: {getattr(exc, 'reason', None) or exc}") from None


@dataclass(frozen=True)
class _Origin:
    """Where a row's files come from: the git directory of its repository, or (gitdir None) the web."""

    repo: str
    commit: str
    gitdir: Path | None
    opener: Opener

    def chunks(self, path: str, media: bool = False) -> Iterator[bytes]:
        """The bytes of `path` at the commit; `media` asks GitHub's LFS media host (web only)."""
        if self.gitdir is not None:
            return _git_chunks(self.gitdir, self.commit, path)
        url = (MEDIA_URL if media else RAW_URL).format(repo=self.repo, commit=self.commit,
                                                       path=urllib.parse.quote(path))
        return _web_chunks(url, self.opener)

    @property
    def name(self) -> str:
        """`mirror` or `web`, as recorded in the index."""
        return "web" if self.gitdir is None else "mirror"


# ---------------------------------------------------------------- writing


def file_digest(path: Path) -> tuple[int, str]:
    """(size in bytes, sha256 hex) of the file at `path`."""
    h, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(CHUNK):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def _write_verified(dest: Path, chunks: Iterator[bytes], size: int | None, sha256: str | None) -> str:
    """Stream `chunks` to `dest` atomically and return their sha256; the file is kept only when
    it has `size` bytes and digest `sha256` (None: unchecked) and is not a Git LFS pointer.
    Raises LfsPointerError or DriveError otherwise, leaving `dest` as it was."""
    h, count, head = hashlib.sha256(), 0, b""
    with atomic_output(dest, suffix=".part") as tmp, closing(chunks):
        with open(tmp, "wb") as f:
            for chunk in chunks:
                if len(head) < len(LFS_POINTER_PREFIX):
                    head += chunk[:len(LFS_POINTER_PREFIX)]
                h.update(chunk)
                count += len(chunk)
                f.write(chunk)
                if size is not None and count > size:
                    raise DriveError(f"{dest.name}: more than the expected {size} bytes")
            f.flush()
            os.fsync(f.fileno())
        digest = h.hexdigest()
        pointer = head.startswith(LFS_POINTER_PREFIX)
        if pointer and (sha256 is None or digest != sha256):
            raise LfsPointerError(f"{dest.name}: got a {count}-byte Git LFS pointer, not the file")
        if size is not None and count != size:
            raise DriveError(f"{dest.name}: {count} bytes, the manifest says {size}")
        if sha256 is not None and digest != sha256:
            raise DriveError(f"{dest.name}: sha256 {digest}, the manifest says {sha256}")
    return digest


def _download(origin: _Origin, path: str, dest: Path, size: int | None = None, sha256: str | None = None) -> str:
    """Fetch `path` from `origin` into `dest` (checked as in _write_verified); from the web, an LFS
    pointer is retried on the media host. Returns the sha256 written."""
    try:
        return _write_verified(dest, origin.chunks(path), size, sha256)
    except LfsPointerError as exc:
        if origin.gitdir is not None:
            raise LfsPointerError(f"{exc} (the mirror {origin.gitdir} lacks the LFS object)") from None
        return _write_verified(dest, origin.chunks(path, media=True), size, sha256)


def gltf_resources(gltf: Path) -> list[str]:
    """The relative URIs (percent-decoded, POSIX, normalised) of a .gltf file's buffers and images;
    data: URIs are skipped. Raises DriveFormatError for bad JSON or a URI leaving the folder."""
    try:
        doc = json.loads(gltf.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DriveFormatError(gltf, f"not glTF JSON: {exc}") from None
    uris = [item.get("uri") for key in ("buffers", "images") for item in doc.get(key, []) if isinstance(item, dict)]
    out = []
    for uri in uris:
        if not isinstance(uri, str) or uri.startswith("data:"):
            continue
        rel = posixpath.normpath(urllib.parse.unquote(uri))
        if urllib.parse.urlsplit(uri).scheme or not _is_relative_path(rel):
            raise DriveFormatError(gltf, f"resource URI {uri!r} is not a path inside the file's folder")
        out.append(rel)
    return sorted(set(out))


def _fetch_resources(row: RealCharacter, origin: _Origin, out: Path) -> tuple[list[str], int]:
    """Fetch the missing external resources of a .gltf row beside it. Returns (their paths
    relative to `out`, how many were written now)."""
    if row.extension != "gltf":
        return [], 0
    repo_dir = posixpath.dirname(row.path_in_repo)
    paths, written = [], 0
    for rel in gltf_resources(out / row.destination):
        local = row.folder / rel
        paths.append(str(local))
        if not (out / local).is_file():
            _download(origin, posixpath.join(repo_dir, rel) if repo_dir else rel, out / local)
            written += 1
    return paths, written


def _is_present(path: Path, row: RealCharacter) -> bool:
    """True when `path` already holds the row's file (size first, then sha256)."""
    return path.is_file() and path.stat().st_size == row.bytes and file_digest(path)[1] == row.sha256


def fetch_row(row: RealCharacter, origin: _Origin, out: Path) -> dict:
    """Fetch one row (and a .gltf's resources) into `out`. Returns its index entry with status
    `written` or `present`; raises DriveError (or OSError) on failure."""
    dest = out / row.destination
    present = _is_present(dest, row)
    if not present:
        _download(origin, row.path_in_repo, dest, row.bytes, row.sha256)
    resources, fetched = _fetch_resources(row, origin, out)
    status = "present" if present and not fetched else "written"
    return _entry(row, status, origin=origin.name, resources=resources)


def _entry(row: RealCharacter, status: str, **extra) -> dict:
    """The index record of `row`: its source, local file (relative to the output folder), status."""
    return {"line": row.line, "identity": row.identity, "split": row.split, "category": row.category,
            "format": row.format, "source": row.key, "file": str(row.destination), "bytes": row.bytes,
            "sha256": row.sha256, "status": status, **extra}


def fetch(manifest: str | os.PathLike, out_dir: str | os.PathLike, mirrors: str | os.PathLike | None = None,
          formats: Iterable[str] | None = None, progress: bool = True, opener: Opener = _urlopen) -> dict:
    """Fetch every row of `manifest` into `out_dir` (layout in the module docstring), from the git
    mirror of its repository under `mirrors` when there is one, else from the web with `opener`.
    Rows already present with the right sha256 are not fetched again; rows not in `formats` are
    `skipped`; a failing row is recorded as `failed` with its error and the others go on.
    Writes and returns the index: {"manifest", "rows": [entry per manifest row], "counts"}."""
    rows = read_manifest(manifest)
    if mirrors is not None and not Path(mirrors).is_dir():
        raise DriveValueError(f"{mirrors}: the mirrors folder does not exist")
    chosen = {r.line for r in select_formats(rows, formats)}
    out = Path(out_dir)
    gitdirs = {repo: find_mirror(mirrors, repo) for repo in sorted({r.repo for r in rows})}
    entries = []
    with Progress(len(chosen), "fetching real characters", enabled=progress) as bar:
        for row in rows:
            if row.line not in chosen:
                entries.append(_entry(row, "skipped"))
                continue
            origin = _Origin(row.repo, row.commit, gitdirs[row.repo], opener)
            try:
                entries.append(fetch_row(row, origin, out))
            except (DriveError, OSError) as exc:
                entries.append(_entry(row, "failed", origin=origin.name, error=str(exc)))
            bar.advance()
    index = {"manifest": str(manifest), "rows": entries, "counts": count_statuses(entries)}
    write_atomic(out / "index.json", [json.dumps(index, indent=1).encode() + b"\n"])
    return index


def count_statuses(entries: list[dict]) -> dict[str, int]:
    """{status: number of entries} over written / present / skipped / failed."""
    return {s: sum(e["status"] == s for e in entries) for s in ("written", "present", "skipped", "failed")}


#: Statuses of an index row whose file is in the folder.
FETCHED = ("written", "present")


def read_index(folder: str | os.PathLike) -> list[dict]:
    """The rows of FOLDER/index.json (see the module docstring); DriveFormatError when it is
    missing or not such an index."""
    path = Path(folder) / "index.json"
    try:
        rows = json.loads(path.read_text())["rows"]
    except FileNotFoundError:
        raise DriveFormatError(path, "no index of real characters (build it with `drive dataset fetch-real`)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DriveFormatError(path, f"not an index of real characters: {exc}") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise DriveFormatError(path, "not an index of real characters: `rows` is not a list of objects")
    return rows

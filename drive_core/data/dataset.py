"""Build, resume and read datasets of rigged characters (the rigger's training data).

Layout of a dataset folder:

    manifest.json          {"format": "drive-dataset", "version": 1, "source": ...,
                            "generator": synthetic.GENERATOR_VERSION or null, "seed": ...,
                            "rest_poses": "random" | "tpose" (synthetic builds),
                            "proportions": "anime" | "chibi" (synthetic builds), "view_size": ...,
                            "points": ..., "splats": ...,
                            "samples": [{"index", "file", "split", "origin"}, ...]}
    samples/000123.npz     one character each (drive_core/data/sample.py documents the arrays)

A sample's origin names what it is built from: "synthetic:SEED" (a procedural character in a
random rest pose), "synthetic-tpose:SEED" (the same character kept in its T-pose: what generator
version 1 made, which the shipped models were trained on), "synthetic-chibi:SEED" (a
super-deformed character in a random rest pose: drive_core.data.proportions) or "file:PATH".

The split is deterministic: a seeded permutation of the indices gives the first
round(N·test_fraction) to "test", the next round(N·val_fraction) to "val", the rest to "train".
A folder written by `drive dataset fetch-real` (it has an index.json) keeps the split and the
category of its manifest instead (`categories` picks some of them; samples carry "category";
`humanoid_rigs` keeps only the files whose rig the importer reads as humanoid, every core body
joint named, whatever their category: the human figures filed as nonhuman).
Sample files are written atomically, so an interrupted build resumes by skipping the files that
exist; the manifest is written before any sample, and a build with other parameters into the
same folder is refused.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from drive_core.errors import DriveError, DriveFormatError
from drive_core.atomic import write_atomic
from drive_core.progress import Progress
from drive_core.data.real_characters import FETCHED, read_index
from drive_core.io.rigged_document import DOCUMENT_EXTENSIONS
from drive_core.data.sample import encode_sample, write_sample
from drive_core.data.synthetic import GENERATOR_VERSION

FORMAT = "drive-dataset"
VERSION = 1
#: Rest poses of a synthetic build -> the origin kind of its samples.
REST_POSES = {"random": "synthetic", "tpose": "synthetic-tpose"}
#: Proportions of a synthetic build: "anime" (MakeHuman's, with the anime targets) or "chibi"
#: (super-deformed, random rest poses only), whose samples have this origin kind.
PROPORTIONS = ("anime", "chibi")
CHIBI_ORIGIN = "synthetic-chibi"


@dataclass(frozen=True)
class BuildSpec:
    """What to build. source: "synthetic" (count characters) or a folder of rigged files.
    rest_poses (synthetic only): "random" (between T- and A-pose) or "tpose" (REST_POSES).
    proportions (synthetic only): one of PROPORTIONS."""

    out: Path
    source: str = "synthetic"
    count: int = 0
    seed: int = 0
    splats: int = 20_000
    view_size: int = 128
    points: int = 2048
    val_fraction: float = 1 / 12
    test_fraction: float = 1 / 12
    rest_poses: str = "random"
    categories: tuple[str, ...] = ()
    proportions: str = "anime"
    humanoid_rigs: bool = False

    def __post_init__(self):
        if self.rest_poses not in REST_POSES:
            raise DriveError(f"unknown rest poses {self.rest_poses!r}: use one of {', '.join(REST_POSES)}")
        if self.proportions not in PROPORTIONS:
            raise DriveError(f"unknown proportions {self.proportions!r}: use one of {', '.join(PROPORTIONS)}")
        if self.proportions == "chibi" and self.rest_poses != "random":
            raise DriveError("chibi characters are built in random rest poses only (leave out --rest-poses tpose)")

    def parameters(self) -> dict:
        synthetic = self.source == "synthetic"
        return {"format": FORMAT, "version": VERSION, "source": self.source,
                "generator": GENERATOR_VERSION if synthetic else None,
                "rest_poses": self.rest_poses if synthetic else None,
                **({"proportions": self.proportions} if synthetic and self.proportions != "anime" else {}),
                "seed": self.seed, "splats": self.splats,
                "view_size": self.view_size, "points": self.points,
                "val_fraction": self.val_fraction, "test_fraction": self.test_fraction,
                **({"categories": list(self.categories)} if self.categories else {}),
                **({"humanoid_rigs": True} if self.humanoid_rigs else {})}


def character_seed(seed: int, index: int) -> int:
    """The seed of character `index` in a synthetic build with `seed` (independent streams)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def assign_splits(count: int, seed: int, val_fraction: float, test_fraction: float) -> list[str]:
    order = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED])).permutation(count)
    n_test, n_val = round(count * test_fraction), round(count * val_fraction)
    split = np.full(count, "train", dtype=object)
    split[order[:n_test]] = "test"
    split[order[n_test:n_test + n_val]] = "val"
    return [str(s) for s in split]


def plan(spec: BuildSpec) -> list[dict]:
    """The manifest's sample list for `spec`."""
    if spec.source == "synthetic":
        kind = CHIBI_ORIGIN if spec.proportions == "chibi" else REST_POSES[spec.rest_poses]
        origins = [f"{kind}:{character_seed(spec.seed, i)}" for i in range(spec.count)]
    else:
        folder = Path(spec.source)
        if not folder.is_dir():
            raise DriveError(f"{folder}: not a folder of rigged files")
        if (folder / "index.json").is_file():
            return _plan_fetched(folder, spec.categories, spec.humanoid_rigs)
        files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in DOCUMENT_EXTENSIONS)
        if not files:
            raise DriveError(f"{folder}: no .glb, .gltf, .vrm or .fbx files")
        origins = [f"file:{p.resolve()}" for p in files]
    splits = assign_splits(len(origins), spec.seed, spec.val_fraction, spec.test_fraction)
    return [{"index": i, "file": f"samples/{i:06d}.npz", "split": s, "origin": o}
            for i, (o, s) in enumerate(zip(origins, splits))]


def _plan_fetched(folder: Path, categories: tuple[str, ...], humanoid_rigs: bool = False) -> list[dict]:
    """The sample list of a `drive dataset fetch-real` folder: its fetched glTF/VRM/FBX rows (in
    index order) with the manifest's split and category; with humanoid_rigs only those whose rig
    imports as humanoid (each file is read: minutes for a hundred FBX files)."""
    rows = read_index(folder)
    known = {str(r.get("category")) for r in rows}
    unknown = set(categories) - known
    if unknown:
        raise DriveError(f"{folder / 'index.json'}: no category {', '.join(sorted(unknown))} "
                         f"(it has {', '.join(sorted(known))})")
    keep = [r for r in rows if r.get("status") in FETCHED
            and Path(str(r.get("file", ""))).suffix.lower() in DOCUMENT_EXTENSIONS
            and (not categories or r.get("category") in categories)]
    if humanoid_rigs:
        keep = [r for r in keep if _imports_as_humanoid(folder / r["file"])]
    if not keep:
        raise DriveError(f"{folder / 'index.json'}: no fetched .glb, .gltf, .vrm or .fbx rows to build from")
    return [{"index": i, "file": f"samples/{i:06d}.npz", "split": r["split"], "category": r["category"],
             "origin": f"file:{(folder / r['file']).resolve()}"} for i, r in enumerate(keep)]


def _imports_as_humanoid(path: Path) -> bool:
    """Whether the rigged file at path imports with every core body joint named (RiggedMesh.humanoid);
    False for a file that does not import."""
    from drive_core.io.gltf import rigged_from_document
    from drive_core.io.rigged_document import read_document

    try:
        return rigged_from_document(read_document(path)).humanoid
    except DriveError:
        return False


def make_character(origin: str, splats: int):
    """The CharacterSample an origin string names (see the module docstring)."""
    kind, _, value = origin.partition(":")
    if kind in REST_POSES.values() or kind == CHIBI_ORIGIN:
        from drive_core.data.synthetic import CHIBI, T_POSE, synthetic_sample

        config = {REST_POSES["tpose"]: T_POSE, CHIBI_ORIGIN: CHIBI}.get(kind)
        return synthetic_sample(int(value), splats, config)
    if kind == "file":
        from drive_core.data.rigged_sample import rigged_sample
        from drive_core.data.sample import CharacterSample

        s = rigged_sample(value, splats, seed=0)
        return CharacterSample(s.gaussians, s.skeleton, s.skin, {"source": s.source})
    raise DriveError(f"unknown sample origin {origin!r}")


def _build_one(job: tuple[str, str, int, int, int]) -> tuple[str, str | None]:
    """Worker: build and write one sample. Returns (file, error message or None)."""

    path, origin, splats, view_size, points = job
    try:
        write_sample(path, encode_sample(make_character(origin, splats), view_size, points))
    except DriveError as exc:
        return path, f"{origin}: {exc}"
    return path, None


def _worker_init() -> None:
    os.environ.setdefault("LP_NUM_THREADS", "1")  # llvmpipe: one thread per worker process


def build(spec: BuildSpec, workers: int = 2, log: Callable[[str], None] = print) -> dict:
    """Build (or resume) the dataset; returns the manifest. Failed samples are reported (and
    have no file), so a rerun retries them."""
    out = Path(spec.out)
    manifest_path = out / "manifest.json"
    samples = plan(spec)
    manifest = {**spec.parameters(), "samples": samples}
    if manifest_path.exists():
        old = read_manifest(out)
        if {k: old.get(k) for k in spec.parameters()} != spec.parameters() or old["samples"] != samples:
            raise DriveError(f"{out}: holds a dataset built with other parameters; use another --out")
    else:
        (out / "samples").mkdir(parents=True, exist_ok=True)
        write_atomic(manifest_path, [json.dumps(manifest, indent=1).encode()])
    pending = [s for s in samples if not (out / s["file"]).exists()]
    if len(pending) < len(samples):
        log(f"resuming: {len(samples) - len(pending)} of {len(samples)} samples already built")
    jobs = [(str(out / s["file"]), s["origin"], spec.splats, spec.view_size, spec.points) for s in pending]
    failures = []
    with Progress(len(jobs), "Building dataset") as bar:
        if workers <= 1:
            results = map(_build_one, jobs)
            for _, error in results:
                if error:
                    failures.append(error)
                bar.advance()
        else:
            os.environ.setdefault("OMP_NUM_THREADS", "1")
            os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
            with multiprocessing.get_context("spawn").Pool(workers, initializer=_worker_init) as pool:
                for _, error in pool.imap_unordered(_build_one, jobs):
                    if error:
                        failures.append(error)
                    bar.advance()
    for error in failures:
        log(f"failed: {error}")
    return manifest


def read_manifest(folder: str | os.PathLike) -> dict:
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise DriveFormatError(path, "no dataset manifest here") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DriveFormatError(path, f"unreadable manifest: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or not isinstance(manifest.get("samples"), list):
        raise DriveFormatError(path, "not a drive dataset manifest")
    return manifest


def sample_path(folder: str | os.PathLike, index: int) -> Path:
    """File of sample `index`; raises DriveError when out of range or not built yet."""
    manifest = read_manifest(folder)
    samples = manifest["samples"]
    if not 0 <= index < len(samples):
        raise DriveError(f"{folder}: index {index} out of range (0..{len(samples) - 1})")
    path = Path(folder) / samples[index]["file"]
    if not path.exists():
        raise DriveError(f"{path}: sample {index} has not been built yet (rerun `drive dataset build`)")
    return path

"""CLI fuzzing of every reader. Prints JSON.

For each reader (PLY, .splat, SPZ, SOG, glTF/GLB/VRM, BVH, rig files) it writes --cases files, each a
valid seed changed by one mutator, and runs the `drive` command that reads it (in this process,
through `drive_core.cli.main`, so thousands of cases take minutes, not hours), each under a time
limit (--timeout, SIGALRM) and the process under an address-space limit (--memory-gb), and
classifies the outcome:

* `clean_error`: exit 2 with one stderr line "drive: error: ..." naming the fuzzed file (or the
  file it refers to: a rig's skin, a glTF's buffer);
* `accepted`: exit 0 (for the hostile mutators that leave nothing to read: a device input, a
  buffer outside the folder, a header claiming 1e11 rows, this is `accepted_invalid`, a failure);
* `read_outside`: /etc/passwd, /dev/zero or /dev/urandom was opened during the case (an audit
  hook on `open` watches every case), whatever the exit status;
* `unnamed_error`: an error line that names no file; `extra_lines`: more than one stderr line;
* `traceback`: any exception escaping the CLI; `timeout`: past the time limit.

Mutators: byte flips, truncation, insertion and deletion of random bytes, numbers in text
replaced by extreme values; and the hostile ones: the input (or a file it refers to) a symlink to
/dev/zero or /dev/urandom, glTF buffer and image uris outside the folder (relative, absolute,
%-encoded, file:), oversized data: URIs, header counts of 1e11.

    .venv/bin/python bench/fuzz_cli.py [--cases 2000] [--readers ply splat spz sog gltf bvh rig] [--seed 0]
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import platform
import re
import resource
import signal
import sys
import tempfile
import time
import traceback
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

HOSTILE_URIS = ["../../../../../etc/passwd", "/etc/passwd", "%2Fetc%2Fpasswd", "..%2F..%2F..%2Fetc%2Fpasswd",
                "file:///etc/passwd", "/dev/zero", "/dev/urandom", "link_to_zero.bin", "link_to_passwd.bin"]
EXTREMES = [b"0", b"-1", b"1e300", b"-1e300", b"2147483648", b"100000000000", b"nan", b"inf", b"1e-300"]


FORBIDDEN = {"/etc/passwd", "/dev/zero", "/dev/urandom"}
OPENED_FORBIDDEN: list[str] = []


def watch_opens(event: str, args: tuple) -> None:
    """sys.addaudithook hook: remember every open of a FORBIDDEN file (through any symlink)."""
    if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        path = os.path.realpath(os.fsdecode(args[0]))
        if path in FORBIDDEN:
            OPENED_FORBIDDEN.append(path)


class CaseTimeout(BaseException):
    """Raised by SIGALRM inside a case (a BaseException, so no `except Exception` swallows it)."""


# ----------------------------------------------------------------------------- seeds
def seeds(folder: Path) -> dict[str, list[Path]]:
    """Valid files per reader, written into `folder`."""
    from rigged_fixtures import write_rigged_character
    from skinned_gltf_builder import build, write_glb, write_gltf
    from test_io_ply import random_gaussians

    from drive_core.io import write_ply, write_sog, write_splat, write_spz

    files = write_rigged_character(folder, n_splats=300)
    write_ply(folder / "seed.ply", random_gaussians(n=8, degree=1))
    write_splat(folder / "seed.splat", random_gaussians(n=8, degree=0))
    for version in (2, 3):
        write_spz(folder / f"seed_v{version}.spz", random_gaussians(n=40, degree=version - 1), version)
    write_sog(folder / "seed.sog", random_gaussians(n=40, degree=1))
    (folder / "gltf").mkdir()
    glb = write_glb(folder / "gltf" / "seed.glb", build())
    gltf = write_gltf(folder / "gltf" / "seed.gltf", build(), embedded=False)
    embedded = write_gltf(folder / "gltf" / "seed_embedded.gltf", build(), embedded=True)
    return {
        "ply": [folder / "seed.ply", files.splats],
        "splat": [folder / "seed.splat"],
        "spz": [folder / "seed_v2.spz", folder / "seed_v3.spz"],
        "sog": [folder / "seed.sog"],
        "gltf": [glb, gltf, embedded],
        "bvh": [REPO / "assets" / "motions" / "walk.bvh", REPO / "assets" / "motions" / "wave.bvh"],
        "rig": [files.splat_rig],
        "_rig": [files.splat_rig],
    }


# ----------------------------------------------------------------------------- mutators
def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    """One random generic change of `data`."""
    b = bytearray(data)
    kind = rng.integers(6)
    at = int(rng.integers(len(b) + 1))
    if kind == 0 and b:
        for _ in range(int(rng.integers(1, 9))):
            b[int(rng.integers(len(b)))] = int(rng.integers(256))
    elif kind == 1:
        del b[at:]
    elif kind == 2:
        b[at:at] = rng.bytes(int(rng.integers(1, 64)))
    elif kind == 3:
        del b[at:at + int(rng.integers(1, 64))]
    elif kind == 4:
        numbers = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(b[:200_000]))]
        if numbers:
            s, e = numbers[int(rng.integers(len(numbers)))]
            b[s:e] = EXTREMES[int(rng.integers(len(EXTREMES)))]
    else:
        chunk = b[at:at + int(rng.integers(1, 256))]
        b[at:at] = chunk * int(rng.integers(1, 4))
    return bytes(b)


def hostile_gltf(seed: Path, out: Path, rng: np.random.Generator) -> str:
    """The glTF `seed` with a buffer or image uri pointing outside its folder or at a device,
    or with an oversized data: URI."""
    doc = json.loads(seed.read_text())
    uri = HOSTILE_URIS[int(rng.integers(len(HOSTILE_URIS)))]
    (out.parent / "link_to_zero.bin").unlink(missing_ok=True)
    (out.parent / "link_to_zero.bin").symlink_to("/dev/zero")
    (out.parent / "link_to_passwd.bin").unlink(missing_ok=True)
    (out.parent / "link_to_passwd.bin").symlink_to("/etc/passwd")
    if rng.random() < 0.2:
        claimed = doc["buffers"][0]["byteLength"]
        uri = "data:application/octet-stream;base64," + base64.b64encode(b"\0" * (claimed * 50 + 1000)).decode()
    if rng.random() < 0.3:  # a base colour texture of every primitive
        doc.setdefault("images", []).append({"uri": uri})
        doc.setdefault("textures", []).append({"source": len(doc["images"]) - 1})
        doc.setdefault("materials", []).append(
            {"pbrMetallicRoughness": {"baseColorTexture": {"index": len(doc["textures"]) - 1}}})
        for mesh in doc.get("meshes", []):
            for primitive in mesh.get("primitives", []):
                primitive["material"] = len(doc["materials"]) - 1
        where = "image"
    else:
        doc["buffers"][0]["uri"] = uri
        where = "buffer"
    out.write_text(json.dumps(doc))
    return f"{where} uri {uri[:60]}"


def case_file(reader: str, seed: Path, folder: Path, rng: np.random.Generator) -> tuple[Path, str | None]:
    """(the file of one case, what makes it hostile (it must not be accepted) or None)."""
    suffix = "".join(seed.suffixes[-2:]) if seed.name.endswith(".rig.json") else seed.suffix
    path = folder / f"case{suffix}"
    for p in folder.iterdir():
        if p.is_symlink() or p.is_file():
            p.unlink()
    roll = rng.random()
    if roll < 0.05:  # the input itself is a device
        device = ["/dev/zero", "/dev/urandom"][int(rng.integers(2))]
        path.symlink_to(device)
        return path, f"input is {device}"
    if reader == "gltf" and seed.suffix == ".gltf" and roll < 0.3:
        return path, hostile_gltf(seed, path, rng)
    if reader == "gltf" and seed.suffix == ".gltf":
        (folder / "seed.bin").write_bytes((seed.parent / "seed.bin").read_bytes())
    if reader == "rig":
        doc = json.loads(seed.read_text())
        skin = seed.with_name(doc["skin"])
        npz_name = "case.rig.npz"
        if roll < 0.15:  # the skin named by the rig is a device or lies outside
            target = ["/dev/urandom", "/dev/zero"][int(rng.integers(2))]
            (folder / npz_name).symlink_to(target)
            doc["skin"] = npz_name
            doc.pop("skin_sha256", None)
            path.write_text(json.dumps(doc))
            return path, f"skin is {target}"
        if roll < 0.25:  # a skin npz with a header claiming 1e11 rows
            member = io.BytesIO()
            np.lib.format.write_array_header_1_0(member, {"descr": "<f4", "fortran_order": False,
                                                          "shape": (10**11, 3)})
            with zipfile.ZipFile(folder / npz_name, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("points.npy", member.getvalue() + b"\0" * 1200)
            doc["skin"] = npz_name
            doc.pop("skin_sha256", None)
            path.write_text(json.dumps(doc))
            return path, "skin header claims 1e11 rows"
        if roll < 0.6:  # the npz mutated (its digest then no longer matches, unless dropped)
            (folder / npz_name).write_bytes(mutate_bytes(skin.read_bytes(), rng))
            doc["skin"] = npz_name
            if rng.random() < 0.5:
                doc.pop("skin_sha256", None)
            path.write_text(json.dumps(doc))
            return path, None
        (folder / npz_name).write_bytes(skin.read_bytes())
        doc["skin"] = npz_name
        path.write_bytes(mutate_bytes(json.dumps(doc, indent=1).encode(), rng))
        return path, None
    data = seed.read_bytes()
    if reader == "ply" and roll < 0.15:
        path.write_bytes(re.sub(rb"element vertex \d+", b"element vertex 100000000000", data, count=1))
        return path, "vertex count 1e11"
    path.write_bytes(mutate_bytes(data, rng))
    return path, None


def command(reader: str, path: Path, work: Path, rig: Path, case: int) -> list[str]:
    """The `drive` arguments that read `path`: glTF files alternate between `import` (skeleton
    and weights) and `info` (the mesh sampled with its materials' colours)."""
    walk = str(REPO / "assets" / "motions" / "walk.bvh")
    if reader in ("ply", "splat", "spz", "sog") or (reader == "gltf" and case % 2):
        return ["info", str(path)]
    if reader == "gltf":
        return ["import", str(path), "-o", str(work / "out.rig.json")]
    if reader == "bvh":
        return ["export", "bvh", "--rig", str(rig), "--motion", str(path), "-o", str(work / "out.bvh")]
    return ["export", "bvh", "--rig", str(path), "--motion", walk, "-o", str(work / "out.bvh")]


# ----------------------------------------------------------------------------- running
def run_case(argv: list[str], names: list[str], timeout: float) -> tuple[str, str]:
    """(outcome, detail) of one `drive` run."""
    from drive_core import cli

    err = io.StringIO()
    OPENED_FORBIDDEN.clear()
    signal.signal(signal.SIGALRM, lambda *a: (_ for _ in ()).throw(CaseTimeout()))
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            status = cli.main(argv)
    except CaseTimeout:
        return "timeout", ""
    except SystemExit as exc:
        status = exc.code
    except BaseException as exc:  # noqa: BLE001 - the point is to catch whatever escapes
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return "traceback", f"{type(exc).__name__}: {str(exc)[:200]} at {where.filename}:{where.lineno}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    lines = [line for line in err.getvalue().splitlines() if not line.startswith("drive: warning:")]
    if OPENED_FORBIDDEN:
        return "read_outside", ", ".join(sorted(set(OPENED_FORBIDDEN)))
    if status == 0:
        return "accepted", ""
    if len(lines) != 1:
        return "extra_lines", "\n".join(lines[:4])
    if not lines[0].startswith("drive: error:") or status != 2:
        return "other_exit", f"{status}: {lines[0]}"
    if not any(n in lines[0] for n in names):
        return "unnamed_error", lines[0]
    return "clean_error", ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--readers", nargs="+", default=["ply", "splat", "spz", "sog", "gltf", "bvh", "rig"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--memory-gb", type=float, default=8.0)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from drive_core import cli  # noqa: F401 - imported before the memory limit
    from drive_core.commands import export  # noqa: F401

    sys.addaudithook(watch_opens)
    soft = int(args.memory_gb * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (soft, resource.getrlimit(resource.RLIMIT_AS)[1]))
    report = {"machine": platform.processor() or platform.machine(), "cases_per_reader": args.cases,
              "timeout_s": args.timeout, "memory_limit_gb": args.memory_gb, "readers": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        seed_files = seeds(tmp / "seeds")
        rig = seed_files["_rig"][0]
        rng = np.random.default_rng(args.seed)
        for reader in args.readers:
            work = tmp / reader
            work.mkdir()
            counts: dict[str, int] = {}
            examples: dict[str, list[str]] = {}
            start = time.perf_counter()
            for i in range(args.cases):
                seed = seed_files[reader][i % len(seed_files[reader])]
                path, hostile = case_file(reader, seed, work, rng)
                outcome, detail = run_case(command(reader, path, work, rig, i), [path.name, "case.rig.npz", "seed.bin"],
                                           args.timeout)
                if outcome == "accepted" and hostile and not hostile.startswith("image uri"):
                    outcome, detail = "accepted_invalid", hostile
                counts[outcome] = counts.get(outcome, 0) + 1
                if outcome not in ("clean_error", "accepted") and len(examples.setdefault(outcome, [])) < 3:
                    examples[outcome].append(detail[-400:])
            report["readers"][reader] = {"counts": counts, "examples": examples,
                                         "seconds": round(time.perf_counter() - start, 1)}
            print(json.dumps({reader: report["readers"][reader]}), file=sys.stderr, flush=True)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

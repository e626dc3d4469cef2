"""The studio's document survives hostile files: each is refused with a message naming it, and
the open splats and their rig stay as they were (no window needed: the studio's own state,
document interface and background loader)."""

from __future__ import annotations

import io
import json
import time
import zipfile
from pathlib import Path

import numpy as np

from app.document_state import DocumentState
from app.loader import BackgroundLoader
from app.state import AppState
from drive_core.io import load_gaussians


def finished(loader: BackgroundLoader):
    deadline = time.time() + 30
    while time.time() < deadline:
        result = loader.poll()
        if result is not None:
            return result
        time.sleep(0.01)
    raise AssertionError("the load never finished")


def hostile_splat_files(folder: Path) -> list[Path]:
    """A device behind a .ply path, a glTF whose buffer lies outside its folder, a PLY claiming
    1e11 splats, random bytes as a .splat."""
    from skinned_gltf_builder import build, write_gltf

    (folder / "zero.ply").symlink_to("/dev/zero")
    model = folder / "model"
    model.mkdir()
    gltf = write_gltf(model / "outside.gltf", build(), embedded=False)
    doc = json.loads(gltf.read_text())
    doc["buffers"][0]["uri"] = "../../../../etc/passwd"
    gltf.write_text(json.dumps(doc))
    (folder / "huge.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000000\n"
                                      b"property float x\nproperty float y\nproperty float z\nend_header\n" + b"\0" * 64)
    (folder / "noise.splat").write_bytes(np.random.default_rng(0).bytes(1000))
    return [folder / "zero.ply", gltf, folder / "huge.ply", folder / "noise.splat"]


def hostile_rig_files(folder: Path, good_rig: Path) -> list[Path]:
    """A rig whose skin header claims 1e11 rows, one whose skin is /dev/urandom, one from another
    save's skin, one with two roots."""
    doc = json.loads(good_rig.read_text())
    out = []
    huge = folder / "huge.rig.npz"
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (10**11, 3)})
    with zipfile.ZipFile(huge, "w") as z:
        z.writestr("points.npy", header.getvalue())
    for name, skin, digest in [("huge", huge.name, None), ("device", "device.rig.npz", None),
                               ("mixed", doc["skin"], "0" * 64)]:
        path = folder / f"{name}.rig.json"
        path.write_text(json.dumps({**doc, "skin": skin, "skin_sha256": digest}))
        out.append(path)
    (folder / "device.rig.npz").symlink_to("/dev/urandom")
    roots = [{**j, "parent": -1} if i == 3 else j for i, j in enumerate(doc["joints"])]
    two_roots = folder / "two_roots.rig.json"
    two_roots.write_text(json.dumps({**doc, "joints": roots}))
    return out + [two_roots]


def test_hostile_files_are_refused_and_the_document_and_rig_stay(tmp_path):
    from rigged_fixtures import write_rigged_character

    files = write_rigged_character(tmp_path)
    state = AppState()
    document = DocumentState(state, reveal=lambda j: None, rig_replaced=lambda: None, history_moved=lambda: None)
    state.open_document(files.splats, load_gaussians(files.splats))
    document.load_rig(files.splat_rig)
    means, skeleton = state.document.gaussians.means.copy(), state.rig.skeleton

    loader = BackgroundLoader()
    for path in hostile_splat_files(tmp_path):
        assert loader.start(path)
        result = finished(loader)
        assert result.gaussians is None and path.name in result.error, result.error
        assert "\n" not in result.error
    for path in hostile_rig_files(tmp_path, files.splat_rig):
        state.clear_error()
        document.load_rig(path)
        assert state.error is not None and (path.name in state.error or ".rig.npz" in state.error), state.error
    loader.shutdown()
    assert state.document.source == files.splats
    np.testing.assert_array_equal(state.document.gaussians.means, means)
    assert state.rig.skeleton is skeleton and state.rig_path == files.splat_rig


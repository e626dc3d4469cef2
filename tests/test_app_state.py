"""The studio's document state and background loader, without a window."""

import time
from pathlib import Path

import numpy as np
import pytest

from app.loader import BackgroundLoader
from app.state import AppState
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians


def blob(n=50):
    rng = np.random.default_rng(0)
    return Gaussians.from_activated(rng.normal(size=(n, 3)), np.full((n, 3), 0.02), np.tile([1.0, 0, 0, 0], (n, 1)),
                                    np.full(n, 0.9), colors=np.full((n, 3), 0.5))


def test_rotations_compose_and_reset_and_always_start_from_the_file():
    state = AppState()
    g = blob()
    state.open_document(Path("a.ply"), g)
    rev = state.revision
    for _ in range(4):
        state.rotate("X", 90)
    assert state.revision == rev + 4
    np.testing.assert_allclose(state.document.orientation, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(state.document.gaussians.means, g.means, atol=1e-5)
    state.rotate("Z", 90)
    np.testing.assert_allclose(state.document.gaussians.means[:, 1], g.means[:, 0], atol=1e-5)
    state.reset_orientation()
    np.testing.assert_array_equal(state.document.gaussians.means, g.means)


def test_an_empty_file_keeps_the_current_document():
    state = AppState()
    state.open_document(Path("a.ply"), blob())
    with pytest.raises(DriveValueError):
        state.open_document(Path("empty.ply"), blob().subset(slice(0, 0)))
    assert state.document.source == Path("a.ply")


def wait(loader):
    deadline = time.time() + 10
    while time.time() < deadline:
        result = loader.poll()
        if result is not None:
            return result
        time.sleep(0.01)
    raise AssertionError("load did not finish")


def test_background_loader_returns_gaussians_or_the_error_message():
    def read(path):
        if path.name == "bad.ply":
            raise DriveFormatError(path, "truncated")
        return blob(7)

    loader = BackgroundLoader(read)
    assert loader.start("good.ply") and not loader.start("other.ply")  # one load at a time
    ok = wait(loader)
    assert len(ok.gaussians) == 7 and ok.error is None
    loader.start("bad.ply")
    bad = wait(loader)
    assert bad.gaussians is None and "bad.ply: truncated" in bad.error
    assert loader.poll() is None and not loader.busy
    loader.shutdown()

"""Shared fixtures: a headless GL context and the optional ../shared/data folder."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


def shared_file(*parts: str) -> Path:
    """A file under ../shared/data; the test is skipped when it is absent (fresh clones)."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is not available (../shared/data is absent)")
    return path


@pytest.fixture(scope="session")
def gl_ctx():
    """A headless GL 4.3 context (EGL). Failing to create one fails the test: CI must have EGL."""
    from drive_core.render.offscreen import shared_headless_context

    return shared_headless_context()

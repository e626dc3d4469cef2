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


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """A 12-character synthetic dataset (4000 splats each, 1024 points), built once per session
    by the real builder: 10 train, 1 val, 1 test."""
    from drive_core.data.dataset import BuildSpec, build

    out = tmp_path_factory.mktemp("tiny_dataset")
    build(BuildSpec(out=out, count=12, seed=3, splats=4000, points=1024), workers=1, log=lambda _: None)
    return out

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


#: (stage, file name under the models folder, extra `drive train` options) of `untrained_models`.
_UNTRAINED_STAGES = (
    ("body", "body.pt", ()),
    ("other", "other.pt", ()),
    ("regression", "baselines/regression.pt", ()),
    ("other_regression", "baselines/other_regression.pt", ()),
    ("body", "baselines/body_noknn.pt", ("--local-k", "0")),
    ("boneflow", "boneflow.pt", ("--encoder", "{body}")),
    ("skin", "skin.pt", ("--encoder", "{body}")),
    ("parts", "parts.pt", ("--encoder", "{other}")),
    ("orientation", "orientation.pt", ()),
)


@pytest.fixture(scope="session")
def untrained_models(tiny_dataset, tmp_path_factory) -> Path:
    """A models folder as `Rigger.from_pretrained` and `drive eval --models` read it (body.pt,
    other.pt, boneflow.pt, skin.pt, parts.pt, orientation.pt, baselines/regression.pt,
    baselines/other_regression.pt and baselines/body_noknn.pt), each made by the real
    `drive train` (one optimiser step, width 32, one layer) and `drive publish`: the right
    format, meaningless weights."""
    from drive_core.cli import main

    root = tmp_path_factory.mktemp("untrained_models")
    models = root / "models"
    for stage, name, extra in _UNTRAINED_STAGES:
        run = root / "runs" / name.replace("/", "_").removesuffix(".pt")
        options = [x.format(body=models / "body.pt", other=models / "other.pt") for x in extra]
        assert main(["train", "--data", str(tiny_dataset), "--stage", stage, "--out", str(run), "--epochs", "1",
                     "--batch-size", "2", "--max-steps", "1", "--width", "32", "--layers", "1", "--limit-val", "1",
                     "--threads", "1", *options]) == 0
        (models / name).parent.mkdir(parents=True, exist_ok=True)
        assert main(["publish", str(run), "--to", str(models / name)]) == 0
    return models

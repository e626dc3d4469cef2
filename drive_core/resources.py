"""Locate the shipped `shaders/` and `assets/` folders from a checkout or an installed wheel."""

from __future__ import annotations

import sysconfig
from functools import cache
from pathlib import Path

from drive_core.errors import DriveError

_CHECKOUT_ROOT = Path(__file__).resolve().parent.parent
_INSTALLED_ROOT = Path(sysconfig.get_path("data")) / "share" / "drive-studio"


@cache
def resource_dir(name: str) -> Path:
    """The folder `name` ("shaders" or "assets"), checkout first, then the installed copy."""
    for root in (_CHECKOUT_ROOT, _INSTALLED_ROOT):
        candidate = root / name
        if candidate.is_dir():
            return candidate
    raise DriveError(
        f"cannot find the '{name}' folder (looked in {_CHECKOUT_ROOT} and {_INSTALLED_ROOT}); "
        "reinstall drive-studio"
    )


def shader_dir() -> Path:
    return resource_dir("shaders")


def asset_path(*parts: str) -> Path:
    """Path of a shipped asset, e.g. asset_path("demo", "demo_character.ply")."""
    return resource_dir("assets").joinpath(*parts)

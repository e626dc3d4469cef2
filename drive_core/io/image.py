"""Write images atomically (temp file + rename)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from drive_core.errors import DriveError


def save_image(path: str | os.PathLike, pixels: np.ndarray) -> None:
    """pixels: (H, W, 3|4) uint8 -> PNG/JPEG chosen by the suffix."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise DriveError(f"{path}: image output must be .png or .jpg")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    try:
        Image.fromarray(np.ascontiguousarray(pixels)).save(tmp, format="PNG" if path.suffix.lower() == ".png" else "JPEG")
        os.replace(tmp, path)
    except OSError as exc:
        raise DriveError(f"{path}: cannot write image: {exc}") from None
    finally:
        if tmp.exists():
            tmp.unlink()

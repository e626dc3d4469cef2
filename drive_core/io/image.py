"""Write images atomically (temp file + rename)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from drive_core.errors import DriveError
from drive_core.atomic import atomic_output


def save_image(path: str | os.PathLike, pixels: np.ndarray) -> None:
    """pixels: (H, W, 3|4) uint8 -> PNG or JPEG, chosen by the suffix."""
    from PIL import Image

    path = Path(path)
    formats = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}
    if path.suffix.lower() not in formats:
        raise DriveError(f"{path}: image output must be .png or .jpg")
    with atomic_output(path, suffix=path.suffix) as tmp:
        Image.fromarray(np.ascontiguousarray(pixels)).save(tmp, format=formats[path.suffix.lower()])

"""Model checkpoint files: plain dicts of tensors and JSON-able values, saved atomically and read
back with `torch.load(weights_only=True)` (no unpickling of arbitrary objects).

{"format": "drive-model", "version": 1, "stage": str, "config": dict, "state": state_dict,
 "metrics": dict, "encoder_digest": str (stages that reuse the body stage's frozen encoders),
 "epoch": int, and for resumable files "optimizer": state_dict, "scheduler": state_dict}
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import torch

from drive_core.errors import DriveFormatError
from drive_core.atomic import atomic_output

FORMAT = "drive-model"


def state_digest(state: dict) -> str:
    """A short digest of a state_dict's tensors (names and values)."""
    h = hashlib.sha256()
    for name in sorted(state):
        h.update(name.encode())
        h.update(state[name].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    payload = {"format": FORMAT, "version": 1, **payload}
    with atomic_output(path, suffix=".pt") as tmp:
        torch.save(payload, tmp)


def load_checkpoint(path: str | os.PathLike, stage: str | None = None) -> dict:
    """Read a checkpoint; a file that is not one (or is of another stage) raises DriveFormatError."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise DriveFormatError(path, "no such checkpoint") from None
    except Exception as exc:  # torch raises many types for corrupt or foreign files
        raise DriveFormatError(path, f"not a readable checkpoint: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DriveFormatError(path, "not a DRiVE model checkpoint")
    if stage is not None and payload.get("stage") != stage:
        raise DriveFormatError(path, f"is a {payload.get('stage')!r} checkpoint, expected {stage!r}")
    return payload

"""Writing the project's procedural motions (drive_core.animation.procedural) as the BVH files
shipped in assets/motions: `python -m drive_core.workflows.motion_assets assets/motions`."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from drive_core.animation.procedural import MOTIONS
from drive_core.io.bvh import write_bvh


def write_motion_assets(folder: str | os.PathLike) -> list[Path]:
    """Write every clip in MOTIONS with its defaults as `folder`/<name>.bvh (centimetres, ZXY
    Euler angles); the folder is created if needed. Returns the paths written."""
    paths = []
    for name, make in MOTIONS.items():
        path = Path(folder) / f"{name}.bvh"
        write_bvh(path, make(), units="cm")
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="write the project's procedural motions as BVH files")
    parser.add_argument("folder", help="output folder, e.g. assets/motions")
    args = parser.parse_args(argv)
    for path in write_motion_assets(args.folder):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

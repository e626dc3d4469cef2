"""Regenerate the documentation's pictures from the bundled demo character (`make pictures`).

    docs/images/studio.png       the studio window with the demo rigged, its skeleton drawn
    docs/images/walk_frames.png  a strip of frames of the rigged demo walking (assets/motions/walk.bvh),
                                 the camera circling it
    docs/images/density.png      the demo's skeleton at three secondary-joint densities (`drive rig
                                 --density`), drawn over the splats (`drive render --rig`)

The demo is rigged once with the shipped models (`drive rig`); the studio runs under Xvfb (as the
GUI tests do: `xvfb-run`, a 1280 x 720 screen) and saves its own window (`drive-studio --screenshot`);
the frames come from `drive animate --frames`, cropped to the character. Both pictures are stored
palettised to stay small.
Work files go to out/pictures/.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "assets" / "demo" / "demo_character.ply"
WALK = REPO / "assets" / "motions" / "walk.bvh"
IMAGES = REPO / "docs" / "images"
WORK = REPO / "out" / "pictures"
SCREEN = "-screen 0 1280x720x24"
WINDOW_SIZE = (1280, 720)
STRIP_FRAMES = 5
FRAME_SIZE = (400, 400)  # of the rendered frames, cropped to the character for the strip
MARGIN = 16  # pixels around the character in the strip
COLOURS = 192  # the palette of the stored pictures
DENSITIES = (0.2, 0.5, 0.8)  # low, the default, high


def run(*cmd: str) -> None:
    print("$", " ".join(cmd), flush=True)
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"),
               DRIVE_STUDIO_CONFIG_DIR=str(WORK / "config"), DRIVE_STUDIO_STATE_DIR=str(WORK / "state"))
    subprocess.run(cmd, check=True, cwd=REPO, env=env)


def save_small(image: Image.Image, path: Path) -> None:
    """`image` as a palettised PNG (the UI's flat colours and the dark background survive intact)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image.convert("RGB").quantize(COLOURS, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    print(f"wrote {path} ({path.stat().st_size // 1024} kB)")


def rig_demo() -> Path:
    rig = WORK / "demo_character.rig.json"
    run(sys.executable, "-m", "drive_core.cli", "rig", str(DEMO), "-o", str(rig))
    return rig


def studio_picture(rig: Path) -> None:
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        sys.exit("xvfb-run is not on PATH (apt-get install xvfb xauth)")
    shot = WORK / "studio.png"
    run(xvfb, "-a", "-s", SCREEN, sys.executable, "-m", "app.main", str(DEMO), "--rig", str(rig),
        "--frames", "30", "--size", *map(str, WINDOW_SIZE), "--screenshot", str(shot))
    save_small(Image.open(shot), IMAGES / "studio.png")


def walk_strip(rig: Path) -> None:
    frames_dir = WORK / "walk_frames"
    shutil.rmtree(frames_dir, ignore_errors=True)
    run(sys.executable, "-m", "drive_core.cli", "animate", str(DEMO), "--rig", str(rig), "--motion", str(WALK),
        "--frames", str(frames_dir), "--camera", "orbit", "--size", *map(str, FRAME_SIZE))
    frames = sorted(frames_dir.glob("frame_*.png"))
    if len(frames) < STRIP_FRAMES:
        sys.exit(f"drive animate wrote {len(frames)} frames, fewer than {STRIP_FRAMES}")
    # evenly over one walk cycle (the clip), first frame included
    picks = [Image.open(frames[round(i * (len(frames) - 1) / STRIP_FRAMES)]).convert("RGB")
             for i in range(STRIP_FRAMES)]
    box = character_box(picks)
    w, h = box[2] - box[0], box[3] - box[1]
    strip = Image.new("RGB", (w * STRIP_FRAMES, h))
    for i, frame in enumerate(picks):
        strip.paste(frame.crop(box), (i * w, 0))
    save_small(strip, IMAGES / "walk_frames.png")


def density_strip() -> None:
    """The demo rigged at each of DENSITIES (same seed, so the same samples decoded three ways),
    each skeleton drawn over the front view, labelled with its density and joint count."""
    import json

    tiles = []
    for density in DENSITIES:
        rig, image = WORK / f"density_{density}.rig.json", WORK / f"density_{density}.png"
        run(sys.executable, "-m", "drive_core.cli", "rig", str(DEMO), "-o", str(rig), "--density", str(density))
        run(sys.executable, "-m", "drive_core.cli", "render", str(DEMO), "--rig", str(rig), "--view", "front",
            "--size", *map(str, FRAME_SIZE), "-o", str(image))
        joints = len(json.loads(rig.read_text())["joints"])
        tiles.append((Image.open(image).convert("RGB"), f"D = {density}: {joints} joints"))
    box = character_box([t for t, _ in tiles])
    w, h = box[2] - box[0], box[3] - box[1]
    strip = Image.new("RGB", (w * len(tiles), h + 24))
    for i, (tile, label) in enumerate(tiles):
        strip.paste(tile.crop(box), (i * w, 24))
        ImageDraw.Draw(strip).text((i * w + 8, 6), label, fill=(230, 230, 230))
    save_small(strip, IMAGES / "density.png")


def character_box(frames: list[Image.Image]) -> tuple[int, int, int, int]:
    """The box holding the character in every frame (off the black background), plus MARGIN."""
    lit = np.zeros(frames[0].size[::-1], dtype=bool)
    for frame in frames:
        lit |= np.asarray(frame).max(axis=2) > 8
    rows, cols = np.flatnonzero(lit.any(axis=1)), np.flatnonzero(lit.any(axis=0))
    h, w = lit.shape
    return (max(int(cols[0]) - MARGIN, 0), max(int(rows[0]) - MARGIN, 0),
            min(int(cols[-1]) + 1 + MARGIN, w), min(int(rows[-1]) + 1 + MARGIN, h))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", type=Path, help="use this rig of the demo instead of rigging it again")
    parser.add_argument("--only", choices=("studio", "walk", "density"), nargs="+",
                        help="regenerate only these pictures")
    args = parser.parse_args(argv)
    WORK.mkdir(parents=True, exist_ok=True)
    only = set(args.only or ("studio", "walk", "density"))
    if only & {"studio", "walk"}:
        rig = args.rig or rig_demo()
        if "studio" in only:
            studio_picture(rig)
        if "walk" in only:
            walk_strip(rig)
    if "density" in only:
        density_strip()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A contact sheet of predicted against reference skeletons (`drive eval ... --sheet OUT.png`):
per character a front and a side tile (the splats dimmed, the reference skeleton in white, the
prediction in red, both framed together), worst character first, as one PNG and as OUT.html (the
same tiles with each character's figures in a table).

**Order.** Worst first by the body mean joint error (same-named body joints, / H); characters
where it is undefined (no body joint names in common) come first, ties and those by body IoU,
lowest first (`worst_first`).

**Tiles.** `character_tiles` renders the Gaussians (when known; otherwise the skeletons alone
on the background) with framed cameras at yaw 0 (front, +Z) and 90 (side, +X) around the box
holding the splats' robust bounds and every joint of both skeletons.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.io.image import save_image
from drive_core.render.camera import Camera
from drive_core.render.views import framed_camera
from drive_core.skeleton import Skeleton

TILE = 192
#: (label, yaw in degrees) of the two tiles of a character.
SHEET_VIEWS = (("front", 0.0), ("side", 90.0))
REFERENCE_COLOR = (255, 255, 255)
PREDICTED_COLOR = (255, 50, 50)
BACKGROUND = (0.08, 0.08, 0.1)
#: How much of the splats' colour a tile keeps, so both skeletons stand out.
SPLAT_DIM = 0.6
COLUMNS = 3
CAPTION = 30  # pixels of text under each character
#: (header, figure key, kind) of the figures shown per character.
FIGURE_COLUMNS = (("body MJE % H", "body_mje", "pct"), ("body IoU %", "body_iou", "pct"),
                  ("all IoU %", "all_iou", "pct"), ("joints", "joints", "count"),
                  ("reference joints", "reference_joints", "count"))


@dataclass
class SheetEntry:
    """One character: its name, tiles ((TILE, TILE, 3) uint8 per SHEET_VIEWS), figures
    (FIGURE_COLUMNS keys; fractions, NaN where undefined) and a note ("" or why splats are
    missing)."""

    name: str
    tiles: tuple[np.ndarray, ...]
    figures: dict = field(default_factory=dict)
    note: str = ""


def draw_in_color(image: np.ndarray, camera: Camera, skeleton: Skeleton, color: tuple[int, int, int],
                  radius: float, filled: bool) -> np.ndarray:
    """image (H, W, 3) uint8 rendered with `camera` -> a copy with every bone and joint of
    `skeleton` in one colour: joints filled dots, or rings when not `filled`."""
    from PIL import Image, ImageDraw

    canvas = Image.fromarray(np.ascontiguousarray(image))
    draw = ImageDraw.Draw(canvas)
    pixels, depth = camera.project(skeleton.positions)
    visible = depth > camera.near
    for parent, child in skeleton.bones():
        if visible[parent] and visible[child]:
            draw.line([tuple(pixels[parent]), tuple(pixels[child])], fill=color, width=1)
    for x, y in pixels[visible]:
        box = [x - radius, y - radius, x + radius, y + radius]
        draw.ellipse(box, fill=color if filled else None, outline=color)
    return np.asarray(canvas)


def tile_cameras(gaussians: Gaussians | None, skeletons: list[Skeleton], size: int = TILE) -> list[Camera]:
    """One framed camera per SHEET_VIEWS around the splats' robust bounds and every joint."""
    points = [s.positions.astype(np.float64) for s in skeletons if len(s)]
    if gaussians is not None and len(gaussians):
        points += list(np.asarray(gaussians.robust_bounds(trim=0.01), dtype=np.float64)[:, None])
    allp = np.concatenate(points, axis=0)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return [framed_camera(lo, hi, yaw, size, size) for _, yaw in SHEET_VIEWS]


def character_tiles(gaussians: Gaussians | None, predicted: Skeleton, reference: Skeleton,
                    size: int = TILE) -> tuple[np.ndarray, ...]:
    """(size, size, 3) uint8 per SHEET_VIEWS: the splats dimmed (or the background alone when
    `gaussians` is None), the reference in REFERENCE_COLOR rings, the prediction in
    PREDICTED_COLOR dots, both in the splats' frame."""
    from drive_core.render.offscreen import render_images, to_uint8

    cameras = tile_cameras(gaussians, [predicted, reference], size)
    if gaussians is not None and len(gaussians):
        # the CPU sort orders equal depths by splat index: the same tiles on every run
        images = render_images(gaussians, cameras, background=BACKGROUND + (1.0,), sort="cpu")
        bases = [(to_uint8(img).astype(np.float32) * SPLAT_DIM).astype(np.uint8) for img in images]
    else:
        bases = [np.full((size, size, 3), np.round(np.array(BACKGROUND) * 255 * SPLAT_DIM), np.uint8)] * len(cameras)
    radius = max(1.5, size / 96)
    return tuple(draw_in_color(draw_in_color(base, cam, reference, REFERENCE_COLOR, radius + 0.5, False),
                               cam, predicted, PREDICTED_COLOR, radius, True) for base, cam in zip(bases, cameras))


class TileCollector:
    """Tiles made while a benchmark runs: `observe` is called with each file's Gaussians and
    skeletons (drive_core.evaluation.real's `observe` hook) and keeps only the small tiles."""

    def __init__(self, size: int = TILE):
        self.size = size
        self.tiles: dict[str, tuple[np.ndarray, ...]] = {}

    def observe(self, name: str, gaussians: Gaussians, predicted: Skeleton, reference: Skeleton) -> None:
        self.tiles[name] = character_tiles(gaussians, predicted, reference, self.size)


# ----------------------------------------------------------------------------- order and layout
def _finite(value) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def worst_first(entries: list[SheetEntry]) -> list[SheetEntry]:
    """Entries by body MJE, largest first (undefined first of all), then body IoU, lowest first."""
    def key(e: SheetEntry):
        mje, iou = e.figures.get("body_mje"), e.figures.get("body_iou")
        return (_finite(mje), -mje if _finite(mje) else 0.0, iou if _finite(iou) else -1.0, e.name)

    return sorted(entries, key=key)


def _figure_text(value, kind: str) -> str:
    if not _finite(value):
        return "-"
    return f"{100 * value:.1f}" if kind == "pct" else f"{value:.0f}"


def caption(entry: SheetEntry) -> str:
    f = entry.figures
    return (f"MJE {_figure_text(f.get('body_mje'), 'pct')}%  bIoU {_figure_text(f.get('body_iou'), 'pct')}%  "
            f"n {_figure_text(f.get('joints'), 'count')}/{_figure_text(f.get('reference_joints'), 'count')}")


def pair_image(entry: SheetEntry) -> np.ndarray:
    """(TILE + CAPTION, 2 TILE, 3) uint8: the tiles side by side over the name and figures."""
    from PIL import Image, ImageDraw, ImageFont

    tiles = np.concatenate(entry.tiles, axis=1)
    h, w = tiles.shape[:2]
    canvas = Image.new("RGB", (w, h + CAPTION), (24, 24, 28))
    canvas.paste(Image.fromarray(tiles), (0, 0))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default(size=11)
    name = entry.name if len(entry.name) <= 60 else "~" + entry.name[-59:]
    draw.text((4, h + 2), name, fill=(235, 235, 235), font=font)
    draw.text((4, h + 16), caption(entry) + (f"  ({entry.note})" if entry.note else ""), fill=(200, 200, 120),
              font=font)
    return np.asarray(canvas)


def sheet_image(entries: list[SheetEntry], columns: int = COLUMNS) -> np.ndarray:
    """(rows (TILE + CAPTION), columns 2 TILE, 3) uint8: pair_image of each entry, row by row,
    in the given order; the empty end of the last row is background."""
    pairs = [pair_image(e) for e in entries]
    ph, pw = pairs[0].shape[:2]
    columns = max(1, min(columns, len(pairs)))
    rows = -(-len(pairs) // columns)
    sheet = np.full((rows * ph, columns * pw, 3), 12, np.uint8)
    for i, pair in enumerate(pairs):
        r, c = divmod(i, columns)
        sheet[r * ph:(r + 1) * ph, c * pw:(c + 1) * pw] = pair
    return sheet


def _png_data_uri(pixels: np.ndarray) -> str:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def sheet_html(entries: list[SheetEntry], png_name: str, title: str) -> str:
    """A self-contained page: legend, a link to the PNG, one table row per entry (in the given
    order) with its tiles and figures."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h, _, _ in FIGURE_COLUMNS)
    rows = []
    for rank, e in enumerate(entries, 1):
        cells = "".join(f"<td>{_figure_text(e.figures.get(k), kind)}</td>" for _, k, kind in FIGURE_COLUMNS)
        note = f"<br><small>{html.escape(e.note)}</small>" if e.note else ""
        rows.append(f"<tr><td>{rank}</td><td>{html.escape(e.name)}{note}</td>"
                    f"<td><img src=\"{_png_data_uri(np.concatenate(e.tiles, axis=1))}\" alt=\"front and side of "
                    f"{html.escape(e.name)}\"></td>{cells}</tr>")
    views = " and ".join(label for label, _ in SHEET_VIEWS)
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title><style>"
            "body{font-family:sans-serif;background:#1b1b1f;color:#ddd} table{border-collapse:collapse} "
            "td,th{padding:4px 8px;border-bottom:1px solid #333;text-align:right} td:nth-child(2){text-align:left}"
            "</style></head><body>\n"
            f"<h1>{html.escape(title)}</h1>\n<p>{len(entries)} characters, worst first (body mean joint error, then "
            f"body IoU). Tiles: {views}; reference skeleton in white rings, prediction in red dots. "
            f"The whole sheet: <a href=\"{html.escape(png_name)}\">{html.escape(png_name)}</a>.</p>\n"
            f"<table><tr><th>#</th><th>file</th><th>{views}</th>{head}</tr>\n" + "\n".join(rows) +
            "\n</table></body></html>\n")


def write_sheet(path: str | os.PathLike, entries: list[SheetEntry], title: str) -> tuple[Path, Path]:
    """Write the PNG at `path` and the page beside it (same name, .html), entries worst first;
    returns both paths."""
    if not entries:
        raise DriveValueError(f"{path}: no character was scored, so there is no contact sheet to write")
    png = Path(path)
    page = png.with_suffix(".html")
    ordered = worst_first(entries)
    save_image(png, sheet_image(ordered))
    write_atomic(page, [sheet_html(ordered, png.name, title).encode("utf-8")])
    return png, page

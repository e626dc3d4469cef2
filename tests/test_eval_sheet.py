"""`drive eval ... --sheet OUT.png` (drive_core.evaluation.sheet): tiles of predicted and reference
skeletons over the splats, worst character first, and the HTML page with each file's figures."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from PIL import Image

from drive_core.cli import main
from drive_core.data.synthetic import generate_character
from drive_core.evaluation import real, sheet
from drive_core.evaluation.sheet import (CAPTION, PREDICTED_COLOR, REFERENCE_COLOR, SPLAT_DIM, TILE, SheetEntry,
                                         character_tiles, tile_cameras, worst_first)
from drive_core.io import save_gaussians
from drive_core.metrics import character_height
from drive_core.render.offscreen import render_images, to_uint8
from drive_core.rig import Rig, write_rig
from drive_core.skeleton import Skeleton
from skinned_gltf_builder import build, write_glb


def _shifted(skeleton: Skeleton, offset) -> Skeleton:
    return Skeleton(skeleton.names, skeleton.parents, skeleton.positions + np.asarray(offset, np.float32),
                    skeleton.groups)


def _near(tile: np.ndarray, xy, color, reach: int = 1) -> bool:
    x, y = (int(v) for v in xy)
    patch = tile[max(0, y - reach):y + reach + 1, max(0, x - reach):x + reach + 1].reshape(-1, 3)
    return bool((patch == np.array(color)).all(axis=1).any())


def test_worst_first_by_body_mje_then_iou():
    nan = float("nan")
    entries = [SheetEntry(name, (), {"body_mje": mje, "body_iou": iou}) for name, mje, iou in
               (("good", 0.02, 0.9), ("worse_iou", 0.10, 0.3), ("undefined", nan, 0.5), ("better_iou", 0.10, 0.5),
                ("worst", 0.30, 0.8))]
    assert [e.name for e in worst_first(entries)] == ["undefined", "worst", "worse_iou", "better_iou", "good"]


def test_tiles_draw_both_skeletons_over_the_dimmed_splats(gl_ctx):
    c = generate_character(1, n_splats=3000)
    ref, pred = c.skeleton, _shifted(c.skeleton, (0.25, 0.0, 0.0))
    tiles = character_tiles(c.gaussians, pred, ref)
    cameras = tile_cameras(c.gaussians, [pred, ref])
    assert len(tiles) == 2 and all(t.shape == (TILE, TILE, 3) and t.dtype == np.uint8 for t in tiles)
    plain = [(to_uint8(i).astype(np.float32) * SPLAT_DIM).astype(np.uint8)
             for i in render_images(c.gaussians, cameras, background=sheet.BACKGROUND + (1.0,), sort="cpu")]
    for tile, base, cam in zip(tiles, plain, cameras):
        pred_px = cam.project(pred.positions)[0]
        assert all(_near(tile, p, PREDICTED_COLOR, 0) for p in pred_px)
        ref_px = cam.project(ref.positions)[0]
        bones = ref.bones()
        midpoints = 0.5 * (ref_px[bones[:, 0]] + ref_px[bones[:, 1]])
        assert np.mean([_near(tile, m, REFERENCE_COLOR) or _near(tile, m, PREDICTED_COLOR) for m in midpoints]) > 0.9
        # farther than 4 px from every bone of both skeletons, the tile is the dimmed render
        rows, cols = np.mgrid[0:TILE, 0:TILE]
        centres = np.stack([cols.ravel() + 0.5, rows.ravel() + 0.5], axis=1)
        a = np.concatenate([pred_px[bones[:, 0]], ref_px[bones[:, 0]]])
        b = np.concatenate([pred_px[bones[:, 1]], ref_px[bones[:, 1]]])
        t = np.clip(((centres[:, None] - a) * (b - a)).sum(-1) / np.maximum(((b - a) ** 2).sum(-1), 1e-9), 0, 1)
        gap = np.linalg.norm(centres[:, None] - (a + t[..., None] * (b - a)), axis=-1).min(axis=1)
        far = (gap > 4).reshape(TILE, TILE)
        assert far.mean() > 0.5 and np.array_equal(tile[far], base[far])
        assert not np.array_equal(tile[~far], base[~far])
    # the front tile sees the 0.25 shift along x across the image, the side tile along its depth
    front, side = (cam.project(pred.positions)[0] - cam.project(ref.positions)[0] for cam in cameras)
    assert np.abs(front[:, 0]).min() > 3 * np.abs(side[:, 0]).max()


def _pairs(tmp_path, shifts: dict, sources: bool = True):
    """pred/ and ref/ rig folders (and src/ splats): each character's prediction is its reference
    moved by shifts[name] (metres along x)."""
    pred, ref, src = (tmp_path / n for n in ("pred", "ref", "src"))
    for folder in (pred, ref, src):
        folder.mkdir()
    heights = {}
    for seed, (name, shift) in enumerate(shifts.items()):
        c = generate_character(seed, n_splats=2000)
        if sources:
            save_gaussians(src / f"{name}.ply", c.gaussians)
        write_rig(ref / f"{name}.rig.json", Rig(c.skeleton, c.skin, f"{name}.ply"))
        write_rig(pred / f"{name}.rig.json", Rig(_shifted(c.skeleton, (shift, 0, 0)), source=f"{name}.ply"))
        heights[name] = character_height(Rig(c.skeleton, c.skin))[0]
    return pred, ref, src, heights


def test_pred_ref_sheet_and_page_worst_first_with_their_figures(tmp_path, gl_ctx, capsys):
    shifts = {"close": 0.01, "far": 0.08, "middle": 0.04}
    pred, ref, src, heights = _pairs(tmp_path, shifts)
    out = tmp_path / "sheet.png"
    assert main(["eval", str(pred), str(ref), "--sheet", str(out), "--sources", str(src)]) == 0
    assert f"wrote {out} and {out.with_suffix('.html')} (3 characters, worst first)" in capsys.readouterr().out
    png = np.asarray(Image.open(out))
    assert png.shape == (TILE + CAPTION, 3 * 2 * TILE, 3)
    page = out.with_suffix(".html").read_text()
    order = re.findall(r"<td>(close|far|middle)", page)
    assert order == ["far", "middle", "close"]
    for name, shift in shifts.items():
        assert f"<td>{100 * shift / heights[name]:.1f}</td>" in page  # body MJE: every joint moved by `shift`
    assert page.count("data:image/png;base64,") == 3
    # the sheet's first pair is the worst character's tiles
    from drive_core.io import load_gaussians
    from drive_core.rig import read_rig

    p, r = read_rig(pred / "far.rig.json").skeleton, read_rig(ref / "far.rig.json").skeleton
    expected = np.concatenate(character_tiles(load_gaussians(src / "far.ply"), p, r), axis=1)
    assert np.array_equal(png[:TILE, :2 * TILE], expected)


def test_pred_ref_without_splats_draws_skeletons_alone_and_says_so(tmp_path, gl_ctx):
    pred, ref, _, _ = _pairs(tmp_path, {"alone": 0.02}, sources=False)
    out = tmp_path / "sheet.png"
    assert main(["eval", str(pred), str(ref), "--sheet", str(out)]) == 0
    page = out.with_suffix(".html").read_text()
    assert "alone.ply not found in" in page
    tile = np.asarray(Image.open(out))[:TILE, :TILE]
    colours = {tuple(c) for c in tile.reshape(-1, 3)}
    background = tuple(np.round(np.array(sheet.BACKGROUND) * 255 * SPLAT_DIM).astype(int))
    assert background in colours and PREDICTED_COLOR in colours and REFERENCE_COLOR in colours


def test_sheet_usage_errors_are_status_2(tmp_path, capsys):
    pred, ref, src, _ = _pairs(tmp_path, {"a": 0.02}, sources=False)
    for argv in (["eval", str(pred), str(ref), "--sources", str(src)],  # --sources without --sheet
                 ["eval", "--data", str(tmp_path), "--sheet", str(tmp_path / "s.png")]):  # synthetic split only
        assert main(argv) == 2
        assert capsys.readouterr().err.strip().startswith("drive: error:")


def test_rigged_folder_sheet_has_the_reports_figures(tmp_path, gl_ctx, monkeypatch):
    flat = tmp_path / "rigged"
    flat.mkdir()
    write_glb(flat / "ladder.glb", build())
    (flat / "broken.glb").write_bytes(b"not a glb")
    monkeypatch.setattr(real, "TEMPLATE_SEEDS", (0,))
    out, report = tmp_path / "sheet.png", tmp_path / "real.json"
    assert main(["eval", "--rigged", str(flat), "--steps", "1", "--threads", "1", "--splats", "800",
                 "--skin-points", "300", "--json", str(report), "--sheet", str(out)]) == 0
    rows = json.loads(report.read_text())["real_characters"]["rigged"]["rows"]
    scored = [r for r in rows if r["status"] == "scored"]
    assert [r["file"] for r in scored] == ["ladder.glb"]
    assert np.asarray(Image.open(out)).shape == (TILE + CAPTION, 2 * TILE, 3)
    page = out.with_suffix(".html").read_text()
    gsdiff = scored[0]["methods"]["gsdiff"]
    assert "ladder.glb" in page and "broken.glb" not in page
    assert f"<td>{gsdiff['joints']}</td><td>{scored[0]['reference_joints']}</td>" in page

"""`drive render FILE --rig R.rig.json`: the skeleton drawn over the splats in the studio's group
colours, from any view and up axis, the rest of the image untouched."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from drive_core.axes import up_axis_matrix
from drive_core.cli import main
from drive_core.data.synthetic import generate_character
from drive_core.io import save_gaussians
from drive_core.render.overlay import GROUP_COLORS
from drive_core.render.views import framed_camera, parse_view
from drive_core.rig import Rig, write_rig
from drive_core.skeleton import Skeleton

SIZE = 240
GROUPS = ("body", "body", "hair", "cloth", "accessory")


def _character(folder, up: str = "+Y"):
    """(splat file, rig file, Gaussians +Y up, skeleton +Y up): five joints of the four groups
    spread over the character; saved in the frame whose up axis is `up`."""
    g = generate_character(0, n_splats=3000).gaussians
    lo, hi = g.robust_bounds(trim=0.01)
    centre, size = 0.5 * (lo + hi), hi - lo
    offsets = np.array([[0, 0, 0], [0, 0.35, 0], [0.3, 0.35, 0], [-0.3, -0.1, 0], [0.3, -0.35, 0]])
    skeleton = Skeleton(("root", "head", "hair", "skirt", "bag"), np.array([-1, 0, 1, 0, 0]),
                        (centre + offsets * size).astype(np.float32), GROUPS)
    to_file = np.linalg.inv(up_axis_matrix(up))
    splats, rig = folder / "char.ply", folder / "char.rig.json"
    save_gaussians(splats, g.transformed(to_file) if up != "+Y" else g)
    write_rig(rig, Rig(skeleton.transformed(to_file) if up != "+Y" else skeleton, source=splats.name))
    return splats, rig, g, skeleton


def _render(splats, out, *extra) -> np.ndarray:
    assert main(["render", str(splats), "-o", str(out), "--size", str(SIZE), str(SIZE), "--sort", "cpu",
                 *extra]) == 0
    return np.asarray(Image.open(out))


def _distance_to_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,) distance of pixel centres (P, 2) to the nearest of the segments a (S, 2) - b (S, 2)."""
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-9), 0, 1)
    nearest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None] - nearest, axis=-1).min(axis=1)


@pytest.mark.parametrize("view", ["front", "orbit:35"])
def test_joints_have_their_group_colour_and_far_pixels_are_the_plain_render(tmp_path, gl_ctx, view):
    splats, rig, g, skeleton = _character(tmp_path)
    plain = _render(splats, tmp_path / "plain.png", "--view", view)
    drawn = _render(splats, tmp_path / "rig.png", "--view", view, "--rig", str(rig))
    lo, hi = g.robust_bounds(trim=0.01)
    cam = framed_camera(lo, hi, parse_view(view), SIZE, SIZE)
    pixels, _ = cam.project(skeleton.positions)
    # the framed camera looks at the box centre, where the root joint is: the image centre
    assert np.allclose(pixels[0], SIZE / 2, atol=1e-3)
    for (x, y), group in zip(pixels, GROUPS):
        assert tuple(drawn[int(y), int(x)]) == GROUP_COLORS[group], group
        assert tuple(plain[int(y), int(x)]) != GROUP_COLORS[group]
    # pixels farther than the joint radius (2) + 2 from every bone and joint are untouched
    rows, cols = np.mgrid[0:SIZE, 0:SIZE]
    centres = np.stack([cols.ravel() + 0.5, rows.ravel() + 0.5], axis=1)
    bones = skeleton.bones()
    far = (_distance_to_segments(centres, pixels[bones[:, 0]], pixels[bones[:, 1]]) > 4.0).reshape(SIZE, SIZE)
    assert far.mean() > 0.9
    assert np.array_equal(drawn[far], plain[far])
    assert not np.array_equal(drawn[~far], plain[~far])


def test_a_z_up_file_gets_its_skeleton_turned_with_the_splats(tmp_path, gl_ctx):
    splats, rig, g, skeleton = _character(tmp_path, up="+Z")
    drawn = _render(splats, tmp_path / "rig.png", "--view", "orbit:35", "--up", "+Z", "--rig", str(rig))
    lo, hi = g.robust_bounds(trim=0.01)
    pixels, _ = framed_camera(lo, hi, 35.0, SIZE, SIZE).project(skeleton.positions)
    for (x, y), group in zip(pixels, GROUPS):
        assert tuple(drawn[int(y), int(x)]) == GROUP_COLORS[group], group


def test_transparent_render_keeps_the_skeleton_opaque(tmp_path, gl_ctx):
    splats, rig, g, skeleton = _character(tmp_path)
    plain = _render(splats, tmp_path / "plain.png", "--transparent")
    drawn = _render(splats, tmp_path / "rig.png", "--transparent", "--rig", str(rig))
    assert drawn.shape == (SIZE, SIZE, 4)
    lo, hi = g.robust_bounds(trim=0.01)
    pixels, _ = framed_camera(lo, hi, 0.0, SIZE, SIZE).project(skeleton.positions)
    x, y = pixels[2].astype(int)  # the hair joint, outside the body
    assert tuple(drawn[y, x]) == GROUP_COLORS["hair"] + (255,)
    untouched = (drawn[..., :3] == plain[..., :3]).all(axis=-1)
    assert np.array_equal(drawn[untouched][:, 3], plain[untouched][:, 3])


def test_a_bad_rig_file_is_one_line_and_status_2(tmp_path, gl_ctx, capsys):
    splats, _, _, _ = _character(tmp_path)
    bad = tmp_path / "bad.rig.json"
    bad.write_text("{ not json")
    assert main(["render", str(splats), "-o", str(tmp_path / "x.png"), "--rig", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("drive: error:") and "bad.rig.json" in err and "\n" not in err
    assert not (tmp_path / "x.png").exists()

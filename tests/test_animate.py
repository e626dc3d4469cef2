"""`drive animate`: MP4 / PNG output, posing through the GPU LBS hook, camera modes, errors."""

from __future__ import annotations

import numpy as np
import pytest
from rigged_fixtures import WALK, write_rigged_character

from drive_core.workflows.animate import animation_frames, camera_path, hips_path
from drive_core.workflows.character import NO_RIG, clip_for_rig, load_character
from drive_core.pose import skeleton_motion
from drive_core.cli import main
from drive_core.io.bvh import read_bvh


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    return write_rigged_character(tmp_path_factory.mktemp("rigged"))


def _args(rigged, *extra):
    return ["animate", str(rigged.splats), "--rig", str(rigged.splat_rig), "--motion", str(WALK), *extra]


def _foreground(frame: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels brighter than the black background."""
    return frame.astype(np.int32).sum(axis=-1) > 30


@pytest.mark.gl
def test_mp4_has_the_clip_frames_at_the_size_and_moves(rigged, tmp_path, gl_ctx):
    from drive_core.io.video import read_video_frames

    out = tmp_path / "walk.mp4"
    assert main(_args(rigged, "-o", str(out), "--size", "160", "120", "--fps", "12", "--camera", "orbit")) == 0
    frames = read_video_frames(out)
    source = read_bvh(WALK)
    assert len(frames) == source.resampled(12).frame_count
    assert abs(len(frames) - source.duration * 12) <= 1
    assert frames[0].shape == (120, 160, 3)
    assert all(_foreground(f).mean() > 0.01 for f in frames)
    assert np.abs(frames[0].astype(np.int32) - frames[len(frames) // 2]).mean() > 1.0


@pytest.mark.gl
def test_frames_option_writes_a_png_sequence(rigged, tmp_path, gl_ctx):
    from PIL import Image

    folder = tmp_path / "frames"
    assert main(_args(rigged, "--frames", str(folder), "--size", "64", "48", "--fps", "6")) == 0
    names = sorted(p.name for p in folder.iterdir())
    assert names == [f"frame_{i:04d}.png" for i in range(read_bvh(WALK).resampled(6).frame_count)]
    assert np.asarray(Image.open(folder / names[-1])).shape == (48, 64, 3)


@pytest.mark.gl
def test_mid_walk_legs_differ_from_the_rest_pose(rigged, gl_ctx):
    character = load_character(rigged.splats, rigged.splat_rig)
    walk = clip_for_rig(character.skeleton, WALK, fps=10, in_place=True)
    rest = skeleton_motion(character.skeleton)
    # in place, the follow camera of every one-frame clip sits where the rest pose is framed
    still, stride, other = (next(animation_frames(character, m, "follow", (128, 128), progress=False))
                            for m in (rest, walk.subclip(2, 3), walk.subclip(5, 6)))
    rows = np.flatnonzero(_foreground(still).any(axis=1))
    top, bottom = rows[0], rows[-1]
    legs = slice(top + int(0.65 * (bottom - top)), bottom + 1)
    head = slice(top, top + int(0.12 * (bottom - top)))  # above the T-pose arms

    def changed(a, b):
        return np.abs(a.astype(np.int32) - b).sum(axis=-1) > 60

    assert changed(stride, still)[legs].mean() > 0.05
    assert changed(stride, other)[legs].mean() > 0.02  # the legs swing between phases of the stride ...
    assert changed(stride, other)[legs].mean() > 3 * changed(stride, other)[head].mean()  # ... the head hardly


@pytest.mark.gl
def test_video_frames_match_the_float_target_image(rigged, gl_ctx):
    """A frame drawn into the 8-bit video target is the RGBA16F render of the same pose and camera
    to within rounding: the blend rounds at each layer instead of once."""
    from drive_core.pose import skinning_matrices
    from drive_core.render.offscreen import OffscreenTarget
    from drive_core.render.splat_renderer import SplatRenderer
    from drive_core.workflows.animate import camera_path

    character = load_character(rigged.splats, rigged.splat_rig)
    walk = clip_for_rig(character.skeleton, WALK, fps=10).subclip(3, 4)
    frame = next(animation_frames(character, walk, "orbit", (160, 120), sort="cpu", progress=False)).astype(np.int32)
    lo, hi = character.gaussians.robust_bounds(trim=0.01)
    camera = camera_path(lo, hi, hips_path(walk), "orbit", walk.fps, 160, 120)[0]
    renderer, target = SplatRenderer(gl_ctx, sort="cpu"), OffscreenTarget(gl_ctx, 160, 120, float_color=True)
    try:
        renderer.set_gaussians(character.gaussians)
        renderer.set_skin(character.skin.joint_index, character.skin.joint_weight)
        renderer.set_bone_matrices(skinning_matrices(walk, character.skeleton)[0])
        target.begin((0.0, 0.0, 0.0, 1.0))
        renderer.render(camera)
        reference = target.read_rgb8().astype(np.int32)
    finally:
        target.release()
        renderer.release()
    assert _foreground(reference).mean() > 0.05
    gap = np.abs(frame - reference)
    assert gap.mean() < 0.3 and np.mean(gap > 2) < 0.02 and gap.max() <= 16


@pytest.mark.gl
def test_follow_camera_keeps_the_walker_centred(rigged, gl_ctx):
    character = load_character(rigged.splats, rigged.splat_rig)
    walk = clip_for_rig(character.skeleton, WALK, fps=8)
    assert np.ptp(hips_path(walk)[:, 2]) > 0.5  # the clip really travels
    for frame in animation_frames(character, walk, "follow", (96, 96), progress=False):
        xs = np.nonzero(_foreground(frame))[1]
        assert abs(xs.mean() - 47.5) < 0.08 * 96


def test_follow_camera_moves_with_the_hips_and_orbit_turns(rigged):
    character = load_character(rigged.splats, rigged.splat_rig)
    walk = clip_for_rig(character.skeleton, WALK, fps=10)
    path = hips_path(walk)
    lo, hi = character.gaussians.robust_bounds(trim=0.01)
    eyes = {mode: np.array([np.linalg.inv(c.view)[:3, 3] for c in camera_path(lo, hi, path, mode, 10.0, 64, 64)])
            for mode in ("follow", "front", "orbit")}
    np.testing.assert_allclose(eyes["follow"][:, [0, 2]] - path[:, [0, 2]],
                               np.broadcast_to(eyes["follow"][0, [0, 2]] - path[0, [0, 2]], (len(path), 2)), atol=1e-6)
    np.testing.assert_allclose(eyes["front"], np.broadcast_to(eyes["front"][0], eyes["front"].shape), atol=1e-9)
    assert np.linalg.norm(eyes["orbit"][-1] - eyes["orbit"][0]) > 0.1


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("drive: error: ")
    return err


def test_missing_rig_is_one_line_where_there_is_nothing_to_rig(rigged, tmp_path, capsys):
    err = _one_line_error(capsys, ["export", "bvh", "--motion", str(WALK), "-o", str(tmp_path / "a.bvh")])
    assert NO_RIG in err and "drive rig" in err


def test_animate_without_a_rig_rigs_the_file_first(rigged, tmp_path, capsys):
    frames = tmp_path / "frames"
    assert main(["animate", str(rigged.splats), "--motion", str(WALK), "--frames", str(frames), "--size", "96", "96",
                 "--fps", "4"]) == 0
    assert "rigging" in capsys.readouterr().err
    assert len(list(frames.glob("frame_*.png"))) > 2


def test_rig_of_another_splat_count_is_one_line(rigged, tmp_path, capsys):
    from drive_core.io import load_gaussians, save_gaussians

    fewer = tmp_path / "fewer.ply"
    save_gaussians(fewer, load_gaussians(rigged.splats).subset(slice(0, 1500)))
    err = _one_line_error(capsys, ["animate", str(fewer), "--rig", str(rigged.splat_rig), "--motion", str(WALK),
                                   "-o", str(tmp_path / "a.mp4")])
    assert "2,000" in err and "1,500" in err and not (tmp_path / "a.mp4").exists()


def test_bad_bvh_is_one_line(rigged, tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    err = _one_line_error(capsys, _args(rigged, "-o", str(tmp_path / "a.mp4"))[:5] + [str(bad), "-o",
                                                                                       str(tmp_path / "a.mp4")])
    assert "bad.bvh" in err


def test_mesh_input_poses_discs_with_their_triangles_weights(rigged):
    """A mesh + its per-vertex rig: every disc carries the barycentric blend of its triangle's
    corner weights, so a disc whose corners all follow one joint follows that joint alone."""
    from drive_core.io.mesh import mesh_to_gaussians
    from drive_core.rig import read_rig

    character = load_character(rigged.mesh, rigged.mesh_rig)
    sampled = mesh_to_gaussians(rigged.mesh)
    vertex_skin = read_rig(rigged.mesh_rig).skin
    np.testing.assert_allclose(character.skin.points, character.gaussians.means)

    def dense(skin):
        out = np.zeros((len(skin), len(character.skeleton)))
        np.add.at(out, (np.arange(len(skin))[:, None], skin.joint_index), skin.joint_weight)
        return out

    expected = np.einsum("nk,nkj->nj", sampled.barycentric, dense(vertex_skin)[sampled.faces[sampled.face_index]])
    got = dense(character.skin)
    four = (expected > 0).sum(axis=1) <= 4  # where the blend has at most 4 joints it is kept exactly
    assert four.mean() > 0.5
    np.testing.assert_allclose(got[four], expected[four], atol=1e-5)
    np.testing.assert_allclose(character.skin.joint_weight.sum(axis=1), 1.0, atol=1e-5)


@pytest.mark.gl
def test_mesh_input_animates(rigged, tmp_path, gl_ctx):
    folder = tmp_path / "frames"
    assert main(["animate", str(rigged.mesh), "--rig", str(rigged.mesh_rig), "--motion", str(WALK),
                 "--frames", str(folder), "--size", "64", "64", "--fps", "4"]) == 0
    frames = sorted(folder.glob("frame_*.png"))
    assert len(frames) == read_bvh(WALK).resampled(4).frame_count


def test_up_axis_turns_splats_and_rig_together(rigged):
    from drive_core.axes import up_axis_matrix

    turned = load_character(rigged.splats, rigged.splat_rig, up="+Z")
    m = up_axis_matrix("+Z")[:3, :3]
    np.testing.assert_allclose(turned.gaussians.means, rigged.character.gaussians.means @ m.T, atol=1e-5)
    np.testing.assert_allclose(turned.skin.points, turned.gaussians.means, atol=1e-5)
    np.testing.assert_allclose(turned.skeleton.positions, rigged.character.skeleton.positions @ m.T, atol=1e-5)

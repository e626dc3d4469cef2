"""Mesh -> Gaussian discs: counts, orientation, colour sources, determinism, transforms, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image
from trimesh.visual import TextureVisuals
from trimesh.visual.material import PBRMaterial

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io import MeshSplats, load_gaussians, mesh_to_gaussians
from drive_core.io.mesh import DEFAULT_RGB, DISC_SPACING_FACTOR, DISC_THICKNESS

RIGGED = Path(__file__).resolve().parents[2] / "shared" / "data" / "rigged"
TEXELS = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 0]]], np.uint8)  # rows top to bottom


def coloured_box(extents=(1.0, 1.0, 1.0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    rng = np.random.default_rng(0)
    box.visual.face_colors = np.concatenate([rng.integers(0, 256, (12, 3)), np.full((12, 1), 255)], axis=1)
    return box


def textured_quad(factor=None) -> trimesh.Trimesh:
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    material = PBRMaterial(baseColorTexture=Image.fromarray(TEXELS), baseColorFactor=factor)
    return trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=TextureVisuals(uv=vertices[:, :2].copy(), material=material))


def disc_normals(m: MeshSplats) -> np.ndarray:
    """(N, 3) axis of each splat's smallest scale."""
    axis = np.argmin(m.gaussians.log_scales, axis=1)
    return np.take_along_axis(m.gaussians.rotations, axis[:, None, None], 2)[:, :, 0]


def assert_on_triangles(m: MeshSplats) -> None:
    corners = m.vertices.astype(np.float64)[m.faces[m.face_index]]
    np.testing.assert_allclose(np.einsum("nk,nkj->nj", m.barycentric, corners), m.gaussians.means, atol=1e-5)
    assert np.all(m.barycentric >= 0) and np.allclose(m.barycentric.sum(1), 1, atol=1e-6)


def test_box_count_surface_normals_and_face_colours():
    box = coloured_box()
    m = mesh_to_gaussians(box, n_splats=3000, seed=1)
    g = m.gaussians
    assert len(g) == 3000 and g.sh_degree == 0
    assert m.face_index.shape == (3000,) and m.barycentric.shape == (3000, 3)
    np.testing.assert_allclose(np.abs(g.means).max(axis=1), 0.5, atol=1e-6)  # on the box surface
    assert_on_triangles(m)
    dots = np.sum(disc_normals(m) * box.face_normals[m.face_index], axis=1)
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)  # outward face normals
    np.testing.assert_allclose(g.base_colors, box.visual.face_colors[m.face_index, :3] / 255, atol=1e-5)
    assert np.all(g.opacities > 0.9)


def test_disc_scales_follow_sample_spacing():
    m = mesh_to_gaussians(coloured_box(), n_splats=600)
    scales = m.gaussians.scales
    spacing = DISC_SPACING_FACTOR * np.sqrt(6.0 / 600)
    np.testing.assert_allclose(scales[:, :2], spacing, rtol=1e-5)
    np.testing.assert_allclose(scales[:, 2], spacing * DISC_THICKNESS, rtol=1e-5)


def test_sampling_is_area_uniform():
    box = trimesh.creation.box(extents=(2.0, 1.0, 1.0))  # the two x sides hold 2 of 10 area units
    m = mesh_to_gaussians(box, n_splats=20000, seed=3)
    on_x_sides = np.abs(np.abs(m.gaussians.means[:, 0]) - 1.0) < 1e-6
    assert abs(on_x_sides.mean() - 0.2) < 0.015


def test_same_seed_same_bytes_other_seed_differs():
    a, b, c = (mesh_to_gaussians(coloured_box(), 500, seed=s) for s in (5, 5, 6))
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        assert getattr(a.gaussians, name).tobytes() == getattr(b.gaussians, name).tobytes()
    assert a.face_index.tobytes() == b.face_index.tobytes()
    assert a.barycentric.tobytes() == b.barycentric.tobytes()
    assert a.gaussians.means.tobytes() != c.gaussians.means.tobytes()
    gen = mesh_to_gaussians(coloured_box(), 500, seed=np.random.default_rng(5))
    assert gen.gaussians.means.tobytes() == a.gaussians.means.tobytes()


def expected_texels(means: np.ndarray) -> np.ndarray:
    """Nearest texel of the 2x2 texture for quad points (uv = xy), (N, 3) in [0, 1]."""
    col = np.minimum((means[:, 0] * 2).astype(int), 1)
    row = np.minimum(((1 - means[:, 1]) * 2).astype(int), 1)
    return TEXELS[row, col] / 255.0


def off_texel_edges(means: np.ndarray) -> np.ndarray:
    return np.all(np.abs(means[:, :2] - 0.5) > 1e-4, axis=1)


def test_texture_colours_with_base_colour_factor_from_glb(tmp_path):
    textured_quad(factor=[0.5, 1.0, 1.0, 1.0]).export(tmp_path / "quad.glb")
    m = mesh_to_gaussians(tmp_path / "quad.glb", n_splats=2000)
    ok = off_texel_edges(m.gaussians.means)
    expected = expected_texels(m.gaussians.means) * [128 / 255, 1.0, 1.0]  # glTF stores the factor as 128
    np.testing.assert_allclose(m.gaussians.base_colors[ok], expected[ok], atol=1e-5)
    np.testing.assert_allclose(disc_normals(m), np.tile([0, 0, 1.0], (2000, 1)), atol=1e-5)


def test_texture_colours_from_obj(tmp_path):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    quad = trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=TextureVisuals(uv=vertices[:, :2].copy(), image=Image.fromarray(TEXELS)))
    quad.export(tmp_path / "quad.obj")
    g = load_gaussians(tmp_path / "quad.obj", n_splats=1000)
    assert len(g) == 1000
    ok = off_texel_edges(g.means)
    np.testing.assert_allclose(g.base_colors[ok], expected_texels(g.means)[ok], atol=1e-5)


def test_vertex_colours_from_ply(tmp_path):
    tri = trimesh.Trimesh([[0, 0, 0], [2, 0, 0], [0, 2, 0]], [[0, 1, 2]], process=False,
                          vertex_colors=[[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255]])
    tri.export(tmp_path / "tri.ply")
    m = mesh_to_gaussians(tmp_path / "tri.ply", n_splats=500)
    np.testing.assert_allclose(m.gaussians.base_colors, m.barycentric, atol=1e-5)
    via_dispatch = load_gaussians(tmp_path / "tri.ply", n_splats=500)
    assert via_dispatch.means.tobytes() == m.gaussians.means.tobytes()


def test_material_colour_and_default_grey(tmp_path):
    box = trimesh.creation.box()
    box.visual = TextureVisuals(material=PBRMaterial(baseColorFactor=[0.2, 0.4, 0.6, 1.0]))
    box.export(tmp_path / "box.glb")
    g = load_gaussians(tmp_path / "box.glb", n_splats=100)
    np.testing.assert_allclose(g.base_colors, np.tile([51, 102, 153], (100, 1)) / 255, atol=1e-5)
    plain = mesh_to_gaussians(trimesh.creation.box(), 100).gaussians
    np.testing.assert_allclose(plain.base_colors, np.tile(DEFAULT_RGB, (100, 1)), atol=1e-5)


def test_scene_node_transforms_and_mirrors(tmp_path):
    scene = trimesh.Scene()
    moved = np.eye(4)
    moved[:3, 3] = [10, 0, 0]
    mirrored = np.diag([-1.0, 1.0, 1.0, 1.0])
    mirrored[:3, 3] = [-10, 0, 0]
    scene.add_geometry(trimesh.creation.box(), node_name="right", transform=moved)
    scene.add_geometry(trimesh.creation.box(), node_name="left", transform=mirrored)
    scene.export(tmp_path / "two.glb")
    for source in (scene, tmp_path / "two.glb"):
        m = mesh_to_gaussians(source, n_splats=4000)
        means = m.gaussians.means
        centre = np.where(means[:, :1] > 0, [10, 0, 0], [-10, 0, 0])
        np.testing.assert_allclose(np.abs(means - centre).max(axis=1), 0.5, atol=1e-5)
        assert 0.4 < np.mean(means[:, 0] > 0) < 0.6
        assert np.all(np.sum(disc_normals(m) * (means - centre), axis=1) > 0.49)  # outward on both boxes
        assert len(m.vertices) == 16 and len(m.faces) == 24
        assert_on_triangles(m)


@pytest.mark.parametrize("ext", [".stl", ".off", ".obj", ".glb"])
def test_other_mesh_formats_load(tmp_path, ext):
    trimesh.creation.icosphere(subdivisions=1).export(tmp_path / f"ball{ext}")
    g = load_gaussians(tmp_path / f"ball{ext}", n_splats=300)
    assert len(g) == 300
    np.testing.assert_allclose(np.linalg.norm(g.means, axis=1), 1.0, atol=0.25)


def bad(tmp_path: Path, name: str, data: bytes | str) -> str:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    with pytest.raises(DriveFormatError) as info:
        load_gaussians(path, n_splats=100)
    assert name in str(info.value)
    return str(info.value)


def test_no_faces(tmp_path):
    assert "no triangle faces" in bad(tmp_path, "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    ply = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
           b"element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n")
    assert "no triangle faces" in bad(tmp_path, "cloud.ply", ply)


def test_zero_area(tmp_path):
    assert "zero surface area" in bad(tmp_path, "flat.obj", "v 0 0 0\nv 1 1 1\nv 2 2 2\nf 1 2 3\n")


def test_nan_vertices(tmp_path):
    assert "NaN" in bad(tmp_path, "nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(DriveFormatError, match="NaN"):
        mesh_to_gaussians(mesh, 10)


def test_unreadable_and_missing_files(tmp_path):
    assert "cannot read mesh" in bad(tmp_path, "garbage.glb", b"glTF\x02\x00\x00\x00" + bytes(range(256)) * 3)
    assert "garbage.gltf" in bad(tmp_path, "garbage.gltf", b"{not json")
    with pytest.raises(DriveFormatError, match="absent.obj"):
        mesh_to_gaussians(tmp_path / "absent.obj")


def test_bad_splat_count():
    with pytest.raises(DriveValueError):
        mesh_to_gaussians(trimesh.creation.box(), n_splats=0)


@pytest.mark.parametrize("path", sorted(RIGGED.glob("*.glb")) + sorted(RIGGED.glob("*.vrm")), ids=lambda p: p.name)
def test_real_rigged_characters(path):
    m = mesh_to_gaussians(path, n_splats=5000, seed=0)
    g = m.gaussians
    assert len(g) == 5000
    for name in ("means", "log_scales", "quats", "opacity_logits", "sh"):
        assert np.all(np.isfinite(getattr(g, name))), name
    assert m.face_index.min() >= 0 and m.face_index.max() < len(m.faces)
    assert_on_triangles(m)
    assert np.all((g.base_colors >= 0) & (g.base_colors <= 1))


def test_skinned_gltf_is_sampled_at_its_bind_pose_with_the_importers_vertices(tmp_path):
    """glTF ignores a skinned mesh node's transform (the builder offsets it by 100 along X), and
    the vertices are the importer's, so a rig written by `drive import` skins them."""
    from skinned_gltf_builder import VERTICES, build, write_glb

    from drive_core.io.gltf import load_rigged

    for variant in (build(), build(rotated_bind=True)):
        path = write_glb(tmp_path / "ladder.glb", variant)
        m = mesh_to_gaussians(path, n_splats=500)
        np.testing.assert_allclose(m.vertices, load_rigged(path).vertices, atol=1e-6)
        np.testing.assert_allclose(m.vertices, VERTICES, atol=1e-5)
        lo, hi = VERTICES.min(axis=0), VERTICES.max(axis=0)
        assert np.all((m.gaussians.means >= lo - 1e-5) & (m.gaussians.means <= hi + 1e-5))
        assert_on_triangles(m)


def test_real_fbx_conversion_keeps_its_metre_height():
    """valid_Asian_F's mesh node scales by 0.01 (an FBX conversion): the bind pose is 1.7 m tall."""
    path = RIGGED / "valid_Asian_F_1_Casual_plain.glb"
    if not path.is_file():
        pytest.skip("../shared/data is absent")
    means = mesh_to_gaussians(path, n_splats=2000).gaussians.means
    assert 1.5 < np.ptp(means[:, 1]) < 1.9

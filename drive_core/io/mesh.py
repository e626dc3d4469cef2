"""Meshes (OBJ, glTF/GLB, VRM, FBX, mesh PLY, STL, OFF, ...) turned into flat Gaussian discs.

The surface is sampled area-uniformly; each sample becomes a disc in the plane of its
triangle (two in-plane scales near the sample spacing, a tiny one along the face normal),
coloured from a glTF SurfaceColour the geometry carries (`drive_core.io.gltf_materials`), else
the base-colour texture, else vertex or face colours, else the material colour, else light grey.
The triangle and barycentric coordinates of every sample are returned so labels on the mesh
(skin weights) can be transferred to the splats.

A skinned glTF/GLB/VRM file is sampled at its bind pose as `drive_core.io.gltf` imports it
(`drive_core.io.gltf_scene`), coloured from the file's materials by our own glTF reader, and its
`vertices` are the importer's: the points a rig made by `drive import` or `drive rig` for that
file skins. An FBX is read as assimp converts it to a GLB (`drive_core.io.fbx`).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.files import read_referenced_file
from drive_core.gaussians import Gaussians
from drive_core.rotation import matrix_to_quat
from drive_core.sh import rgb_to_sh_dc
from drive_core.io.gltf import rigged_from_document
from drive_core.io.gltf_materials import METADATA_KEY, SurfaceColour
from drive_core.io.gltf_scene import bind_pose_scene
from drive_core.io.fbx import fbx_as_glb, is_fbx_path
from drive_core.io.rigged_document import DOCUMENT_EXTENSIONS, read_document

MESH_EXTENSIONS = (".obj", ".glb", ".gltf", ".vrm", ".fbx", ".ply", ".stl", ".off")
_FILE_TYPES = {".vrm": "glb"}  # extensions trimesh does not know by name
MAX_REFERENCED_BYTES = 1 << 30  # a material library, texture or buffer a mesh file names

DISC_SPACING_FACTOR = 0.9  # in-plane std = factor * sqrt(area / n): neighbouring discs overlap
DISC_THICKNESS = 0.01  # normal-direction std as a fraction of the in-plane std
DISC_OPACITY = 0.95
DEFAULT_RGB = (0.8, 0.8, 0.8)


@dataclass(frozen=True)
class MeshSplats:
    """Gaussians sampled from a mesh, with where each one came from.

    gaussians: N discs, SH degree 0.
    face_index: (N,) int64 index into `faces` of the triangle each splat lies on.
    barycentric: (N, 3) float32 weights of that triangle's corners (rows sum to 1).
    vertices: (V, 3) float32 mesh vertices, every scene node's transform applied.
    faces: (F, 3) int64 triangles, indices into `vertices` (parts concatenated in scene order).
    """

    gaussians: Gaussians
    face_index: np.ndarray
    barycentric: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True)
class _Part:
    """One mesh instance in world space with what is needed to colour it.

    vertices (V, 3) float64, faces (F, 3) int64; at most one colour source is used, in this
    order: surface (a glTF primitive's colour over the V vertices); uv (V, 2) + texture
    (H, W, 4) uint8 times factor (4,) in [0, 1]; vertex_rgb (V, 3) in [0, 1]; face_rgb (F, 3)
    in [0, 1]; rgb (3,).
    """

    vertices: np.ndarray
    faces: np.ndarray
    surface: SurfaceColour | None = None
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    factor: np.ndarray | None = None
    vertex_rgb: np.ndarray | None = None
    face_rgb: np.ndarray | None = None
    rgb: tuple[float, float, float] = DEFAULT_RGB


def _load_scene(source, path):
    import trimesh  # imported here and in _parts: it takes ~0.8 s, and splat files never need it

    if isinstance(source, trimesh.Scene):
        return source
    if isinstance(source, trimesh.Trimesh):
        return trimesh.Scene(source)
    if not os.path.isfile(source):
        raise DriveFormatError(path, "no such file")
    ext = os.path.splitext(os.fspath(source))[1].lower()
    with open(source, "rb") as f:
        return trimesh.load_scene(f, file_type=_FILE_TYPES.get(ext, ext.lstrip(".")), process=False,
                                  resolver=_folder_resolver(source))


def _folder_resolver(source):
    """A trimesh resolver for the files a mesh file names (an OBJ's material library and
    textures, a glTF's buffers and images): only regular files inside the mesh's own folder,
    read by `read_referenced_file` (trimesh drops a material it cannot get)."""
    from trimesh.resolvers import Resolver

    class FolderResolver(Resolver):
        def __init__(self, document):
            self.document = document

        def get(self, name):
            return read_referenced_file(self.document, str(name), "referenced file", MAX_REFERENCED_BYTES)

        def write(self, name, data):
            raise DriveValueError("mesh files are read, not written, through their folder")

        def namespaced(self, namespace):
            return FolderResolver(os.path.join(os.path.dirname(self.document), namespace, "_"))

        def keys(self):
            return []

    return FolderResolver(source)


def _skinned_file(path: str | None):
    """(the imported RiggedMesh, its GltfDocument) of a skinned glTF/GLB/VRM/FBX file at `path`,
    else None. Its bind pose is the surface: trimesh would place a skinned mesh by its node's
    transform, which glTF says to ignore. A glTF file the strict reader refuses, or a skinned one
    the importer refuses (with a warning), is left to trimesh; an FBX that does not convert raises."""

    if path is None or os.path.splitext(path)[1].lower() not in DOCUMENT_EXTENSIONS:
        return None
    try:
        doc = read_document(path)
    except DriveError:
        if is_fbx_path(path):  # nothing else reads an FBX
            raise
        return None
    if not doc.gltf.skins:
        return None
    try:
        return rigged_from_document(doc), doc
    except DriveError as exc:
        warnings.warn(f"{exc}; sampling the mesh as trimesh places it", stacklevel=3)
        return None


def _shading(geom, n_vertices: int, n_faces: int) -> dict:
    """Colour fields of `_Part` for a trimesh geometry (see `_Part`)."""
    surface = geom.metadata.get(METADATA_KEY)
    if isinstance(surface, SurfaceColour):
        return dict(surface=surface)
    visual = geom.visual
    kind = getattr(visual, "kind", None)
    if kind == "texture":
        material = visual.material
        image = getattr(material, "baseColorTexture", None)
        if image is None:
            image = getattr(material, "image", None)
        factor = getattr(material, "baseColorFactor", None)
        uv = visual.uv
        if image is not None and uv is not None and np.shape(uv) == (n_vertices, 2) and min(image.size) > 0:
            texture = np.asarray(image.convert("RGBA"), dtype=np.uint8)
            factor = np.ones(4) if factor is None else np.asarray(factor, dtype=np.float64).reshape(4) / 255.0
            return dict(uv=np.nan_to_num(np.asarray(uv, dtype=np.float64)), texture=texture, factor=factor)
        if factor is not None:
            return dict(rgb=tuple(np.asarray(factor, dtype=np.float64).reshape(4)[:3] / 255.0))
        if hasattr(material, "diffuse"):  # SimpleMaterial (OBJ/MTL): Kd
            return dict(rgb=tuple(np.asarray(material.diffuse, dtype=np.float64).reshape(4)[:3] / 255.0))
        return {}
    if kind == "vertex":
        colors = np.asarray(visual.vertex_colors)
        if colors.shape[0] == n_vertices:
            return dict(vertex_rgb=colors[:, :3].astype(np.float64) / 255.0)
    if kind == "face":
        colors = np.asarray(visual.face_colors)
        if colors.shape[0] == n_faces:
            return dict(face_rgb=colors[:, :3].astype(np.float64) / 255.0)
    return {}


def _parts(scene) -> list[_Part]:
    import trimesh

    parts = []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry.get(name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        m = np.asarray(transform, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):  # non-finite results are rejected later
            vertices = np.asarray(geom.vertices, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]
        faces = np.asarray(geom.faces, dtype=np.int64).reshape(-1, 3)
        if np.linalg.det(m[:3, :3]) < 0:  # a mirroring node: keep the winding outward
            faces = faces[:, ::-1]
        parts.append(_Part(vertices, faces, **_shading(geom, len(vertices), len(faces))))
    return parts


def _texture_lookup(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Nearest texel (repeat wrap) of texture (H, W, 4) at uv (M, 2), v up -> (M, 4) in [0, 1]."""
    h, w = texture.shape[:2]
    u, v = uv[:, 0] % 1.0, uv[:, 1] % 1.0
    col = np.minimum((u * w).astype(np.int64), w - 1)
    row = np.minimum(((1.0 - v) * h).astype(np.int64), h - 1)
    return texture[row, col].astype(np.float64) / 255.0


def _colors(part: _Part, local_face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """(M, 3) colours in [0, 1] of samples on `part` at faces local_face (M,), bary (M, 3)."""
    corners = part.faces[local_face]
    if part.surface is not None:
        return part.surface.at(corners, bary)[:, :3]
    if part.texture is not None:
        uv = np.einsum("mk,mkj->mj", bary, part.uv[corners])
        return (_texture_lookup(part.texture, uv) * part.factor)[:, :3]
    if part.vertex_rgb is not None:
        return np.einsum("mk,mkj->mj", bary, part.vertex_rgb[corners])
    if part.face_rgb is not None:
        return part.face_rgb[local_face]
    return np.broadcast_to(np.asarray(part.rgb, dtype=np.float64), (len(local_face), 3))


def mesh_to_gaussians(source, n_splats: int = 100_000, seed: int | np.random.Generator = 0) -> MeshSplats:
    """Sample `n_splats` discs on the surface of a mesh file (path) or a trimesh Trimesh/Scene.

    The same seed gives the same bytes. Raises DriveFormatError naming the file when it cannot
    be read or has no usable surface (no faces, zero area, NaN vertices).
    """
    n_splats = int(n_splats)
    if n_splats < 1:
        raise DriveValueError(f"n_splats must be at least 1, got {n_splats}")
    path = os.fspath(source) if isinstance(source, (str, os.PathLike)) else None
    rigged, doc = _skinned_file(path) or (None, None)

    try:
        if rigged is not None:
            parts = _parts(bind_pose_scene(rigged, doc=doc)[0])
        elif path is not None and is_fbx_path(path):  # an FBX without skins: trimesh reads its conversion
            with fbx_as_glb(path) as glb:
                parts = _parts(_load_scene(glb, path))
        else:
            parts = _parts(_load_scene(source, path))
    except DriveError:
        raise
    except Exception as exc:  # trimesh and PIL raise anything from KeyError to struct.error
        raise DriveFormatError(path, f"cannot read mesh: {type(exc).__name__}: {exc}") from None
    if not parts:
        raise DriveFormatError(path, "no triangle faces in the file")
    vertices = np.concatenate([p.vertices for p in parts])
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets)])
    face_part = np.repeat(np.arange(len(parts)), [len(p.faces) for p in parts])
    face_start = np.cumsum([0] + [len(p.faces) for p in parts])
    if not np.all(np.isfinite(vertices)):
        raise DriveFormatError(path, "NaN or infinite vertex coordinates")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise DriveFormatError(path, "face indices outside the vertex list")

    tri = vertices[faces]  # (F, 3, 3)
    with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: caught just below
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = 0.5 * np.linalg.norm(cross, axis=1)
        cumulative = np.cumsum(area)
    total = float(cumulative[-1])
    if not np.isfinite(total):
        raise DriveFormatError(path, "the surface area overflows (coordinates too large)")
    if total <= 0.0:
        raise DriveFormatError(path, "the mesh has zero surface area")

    rng = np.random.default_rng(seed)
    pick, r2 = rng.random((2, n_splats))
    face_index = np.minimum(np.searchsorted(cumulative, pick * total, side="right"), len(faces) - 1)
    s = np.sqrt(rng.random(n_splats))
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)
    means = np.einsum("nk,nkj->nj", bary, tri[face_index])

    normal = cross[face_index] / np.linalg.norm(cross[face_index], axis=1, keepdims=True)
    edge = tri[face_index, 1] - tri[face_index, 0]
    tangent = edge / np.linalg.norm(edge, axis=1, keepdims=True)
    frame = np.stack([tangent, np.cross(normal, tangent), normal], axis=2)  # columns t, b, n

    rgb = np.empty((n_splats, 3))
    for i, part in enumerate(parts):
        mask = face_part[face_index] == i
        rgb[mask] = _colors(part, face_index[mask] - face_start[i], bary[mask])
    spacing = DISC_SPACING_FACTOR * np.sqrt(total / n_splats)
    log_scales = np.log(spacing * np.array([1.0, 1.0, DISC_THICKNESS]))
    if not (np.all(np.isfinite(log_scales)) and np.all(np.isfinite(means.astype(np.float32)))):
        raise DriveFormatError(path, "mesh coordinates are too large or too small for float32 splats")
    gaussians = Gaussians(
        means=means,
        log_scales=np.broadcast_to(log_scales, (n_splats, 3)),
        quats=matrix_to_quat(frame),
        opacity_logits=np.full(n_splats, np.log(DISC_OPACITY / (1.0 - DISC_OPACITY))),
        sh=rgb_to_sh_dc(np.clip(rgb, 0.0, 1.0))[:, None, :],
    )
    if rigged is not None:  # the same triangles, indexed as the importer (and its rig files) list the vertices
        vertices, faces = rigged.vertices, rigged.faces
    return MeshSplats(
        gaussians=gaussians,
        face_index=face_index.astype(np.int64),
        barycentric=bary.astype(np.float32),
        vertices=vertices.astype(np.float32),
        faces=faces,
    )

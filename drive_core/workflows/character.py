"""A rigged character and a clip for it, as the animate and export commands load them.

`load_character` reads the Gaussians and their rig (turned to +Y up together) and checks the rig
skins exactly those splats; `clip_for_rig` reads a BVH, retargets it onto the rig's skeleton, runs
the spring bones (colliders fitted to the skinned points), and resamples it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from drive_core.motion import Motion
from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import Rig, SkinWeights, read_rig
from drive_core.skeleton import Skeleton
from drive_core.animation.colliders import body_colliders
from drive_core.animation.retarget import retarget
from drive_core.animation.springs import simulate
from drive_core.axes import up_axis_matrix
from drive_core.io import declares_splats, load_gaussians
from drive_core.io.motion_file import read_motion
from drive_core.io.mesh import MESH_EXTENSIONS, mesh_to_gaussians
from drive_core.io.ply import read_file_bytes, read_ply_header
from drive_core.rigging.rigger import Rigger
from drive_core.sparse_weights import barycentric_rows


#: What a command that has no splats to rig says without --rig (one line, shown by the CLI).
NO_RIG = "this command needs a rig: pass --rig NAME.rig.json (make one with `drive rig FILE`)"


@dataclass(frozen=True)
class Character:
    """gaussians: N splats, +Y up. skeleton: the rig's joints in the same frame. skin: top-4
    weights whose points (N, 3) are the splats' means, in the same frame. springs: the rig's
    per-chain spring settings (gravity turned into the same frame)."""

    gaussians: Gaussians
    skeleton: Skeleton
    skin: SkinWeights
    springs: dict = field(default_factory=dict)


def require_rig(rig_path: str | os.PathLike | None) -> Rig:
    """Read the rig named by --rig; without one, raise the one-line NO_RIG error."""
    if rig_path is None:
        raise DriveError(NO_RIG)
    return read_rig(rig_path)


def rig_automatically(g: Gaussians, source: str | os.PathLike, skin_points: np.ndarray | None = None) -> Rig:
    """Rig `g` (+Y up) with the shipped models, for commands run without --rig; says so on stderr."""
    import sys


    print(f"drive: no --rig given: rigging {os.fspath(source)} with the shipped models "
          "(save a rig with `drive rig` to reuse or edit it)", file=sys.stderr)
    result = Rigger.from_pretrained().rig(g, skin_points=skin_points, up="+Y", source=os.path.basename(source))
    for warning in result.warnings:
        print(f"drive: warning: {warning}", file=sys.stderr)
    return result.rig


def skin_for(rig: Rig, rig_path: str | os.PathLike, count: int, what: str) -> SkinWeights:
    """The rig's skin, checked to cover `count` elements (`what`: "splats", "mesh vertices")."""
    if rig.skin is None:
        raise DriveFormatError(rig_path, "the rig has no skin weights (a skeleton-only rig cannot be posed)")
    if len(rig.skin) != count:
        raise DriveFormatError(rig_path, f"the rig skins {len(rig.skin):,} points but the input has {count:,} {what}")
    return rig.skin


def is_mesh_file(path: str | os.PathLike) -> bool:
    """Whether `path` is a mesh rather than splats: a mesh extension, or a PLY with faces and no
    splat properties."""

    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext != ".ply":
        return ext in MESH_EXTENSIONS and not declares_splats(path)
    header = read_ply_header(read_file_bytes(path), path)
    vertex = header.element("vertex")
    names = vertex.names if vertex is not None else []
    return header.element("face") is not None and "f_dc_0" not in names and "scale_0" not in names


def load_character(input_path: str | os.PathLike, rig_path: str | os.PathLike | None, up: str = "+Y") -> Character:
    """Gaussians from `input_path` and their rig from `rig_path` (None: rigged now by the shipped
    models), both turned from the file's `up` axis to +Y up. A mesh becomes discs on its surface
    (its rig skins the vertices; see `_mesh_character`)."""

    m = up_axis_matrix(up)
    if is_mesh_file(input_path):
        return _mesh_character(input_path, rig_path, m)
    g = load_gaussians(input_path)
    if rig_path is None:
        g = g.transformed(m)
        rig = rig_automatically(g, input_path)
        return Character(g, rig.skeleton, rig.skin)
    rig = read_rig(rig_path)
    skin = skin_for(rig, rig_path, len(g), "splats")
    skeleton = rig.skeleton
    if up != "+Y":
        g, skeleton = g.transformed(m), skeleton.transformed(m)
        skin = SkinWeights(skin.points.astype(np.float64) @ m[:3, :3].T + m[:3, 3], skin.joint_index, skin.joint_weight)
    return Character(g, skeleton, skin, turned_springs(rig.springs, m))


def turned_springs(springs: dict, m: np.ndarray) -> dict:
    """Per-chain spring settings with their gravity directions rotated by `m` (4, 4)."""
    return {name: replace(p, gravity_dir=tuple(np.asarray(m)[:3, :3] @ np.asarray(p.gravity_dir)))
            for name, p in springs.items()}


def _mesh_character(input_path: str | os.PathLike, rig_path: str | os.PathLike | None, m: np.ndarray) -> Character:
    """Discs sampled on a mesh (drive_core.io.mesh) and their rig, turned by `m` (4, 4). A rig file
    skins the mesh's vertices; each disc takes its triangle's corner weights blended by its
    barycentric coordinates. Without a rig the discs are rigged directly."""

    sampled = mesh_to_gaussians(input_path)
    g = sampled.gaussians.transformed(m)
    if rig_path is None:
        rig = rig_automatically(g, input_path)
        return Character(g, rig.skeleton, rig.skin)
    rig = read_rig(rig_path)
    vertex_skin = skin_for(rig, rig_path, len(sampled.vertices), "mesh vertices")
    index, weight = barycentric_rows(vertex_skin.joint_index, vertex_skin.joint_weight,
                                     sampled.faces[sampled.face_index], sampled.barycentric, len(rig.skeleton))
    return Character(g, rig.skeleton.transformed(m), SkinWeights(g.means, index, weight), turned_springs(rig.springs, m))


def retargeted_clip(skeleton: Skeleton, clip_path: str | os.PathLike, in_place: bool = False) -> Motion:
    """The clip (BVH or VRM Animation) at `clip_path` retargeted onto `skeleton` (+Y up), its
    secondary joints not yet simulated. A bad file or one that cannot drive the rig raises
    DriveFormatError naming it."""
    source = read_motion(clip_path)
    try:
        return retarget(source, skeleton, in_place=in_place).motion
    except DriveValueError as exc:
        raise DriveFormatError(clip_path, f"cannot retarget onto the rig: {exc}") from None


def clip_for_rig(skeleton: Skeleton, clip_path: str | os.PathLike, fps: float | None = None,
                 in_place: bool = False, points: np.ndarray | None = None, springs: dict | None = None) -> Motion:
    """The clip (BVH or VRM Animation) at `clip_path` retargeted onto `skeleton` (+Y up), with
    spring bones for the hair and cloth joints, resampled to `fps` (None: the clip's own rate).
    A Motion over the skeleton's joints. points: (N, 3) the rig's skinned points at rest, to fit
    the body colliders' radii to the character (default: radii from its height). springs:
    per-chain SpringParams (Rig.springs; the others use their group's defaults)."""
    motion = retargeted_clip(skeleton, clip_path, in_place)
    motion = simulate(motion, skeleton, springs, colliders=body_colliders(skeleton, points))
    return motion if fps is None else motion.resampled(fps)

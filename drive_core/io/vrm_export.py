"""VRM 1.0 (.vrm) export of a rigged mesh character: a GLB with VRMC_vrm and VRMC_springBone.

The skinned mesh is `gltf_export.rigged_document`'s (joint nodes translated by their rest
offsets, no rotations, inverse bind matrices T(-rest)), with one primitive per part of the source
mesh and its material. On top of it:

* `VRMC_vrm` (specVersion 1.0): `meta` (name, authors and the licence fields of `VrmMeta`, the
  licence document https://vrm.dev/licenses/1.0/) and `humanoid.humanBones`, the VRM bone of
  every joint whose VRoid name has one (body, fingers, eyes: `humanoid_bones`). The required
  bones (`REQUIRED_BONES`) must all be there, and each bone must lie below the nearest of its
  VRM parents the rig has; otherwise the export fails naming what is missing.
* `VRMC_springBone` (specVersion 1.0): one collider per `SpringCollider` (a sphere where offset
  and tail coincide, else a capsule; in the joint's frame, which is the world frame turned by
  nothing since joints rest unrotated), all in one collider group "body", and one spring per
  `SpringChain` whose joints carry its SpringParams one to one (stiffness, dragForce,
  gravityPower, gravityDir, hitRadius: both read them per 1/60 s step). A VRM spring's last joint
  is only its tail, so each chain ends in an extra node, a child of its last joint at the chain's
  virtual tail (`<last joint>_tail`), which no vertex is skinned to.
* Materials: `KHR_materials_unlit` with the part's base colour factor, its base colour texture
  (PNG, with TEXCOORD_0 in the glTF convention and the source sampler's wrap modes) and its
  vertex colours (COLOR_0). Every primitive shares the vertex attributes; vertices of parts
  without a texture get uv (0, 0), those without vertex colours white.

Coordinates are the caller's: VRM 1.0 wants metres, +Y up and the model facing +Z (its left hand
at +X), the rig format's frame; `drive_core.workflows.export.export_vrm` turns a rig that faces
elsewhere first.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveValueError
from drive_core.io.gltf_export import ARRAY_BUFFER, FLOAT, Binary, glb_bytes, rigged_document
from drive_core.io.gltf_materials import SurfaceColour, primitive_colours
from drive_core.io.humanoid import vrm_names
from drive_core.io.mesh import _load_scene, _parts, _skinned_file
from drive_core.rig import SkinWeights
from drive_core.skeleton import Skeleton
from drive_core.spring_params import SpringParams

LICENSE_URL = "https://vrm.dev/licenses/1.0/"
UNLIT = "KHR_materials_unlit"
#: The humanoid bones a VRM 1.0 model must have.
REQUIRED_BONES = ("hips", "spine", "head", *(f"{side}{part}" for side in ("left", "right") for part in (
    "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")))
AVATAR_PERMISSIONS = ("onlyAuthor", "onlySeparatelyLicensedPerson", "everyone")
COMMERCIAL_USAGES = ("personalNonProfit", "personalProfit", "corporation")
CREDIT_NOTATIONS = ("required", "unnecessary")
MODIFICATIONS = ("prohibited", "allowModification", "allowModificationRedistribution")


def _vrm_parents() -> dict[str, tuple[str, ...]]:
    """VRM bone -> its parent bones in the VRM 1.0 hierarchy, nearest first (the spec's table)."""
    torso = {"hips": (), "spine": ("hips",), "chest": ("spine",), "upperChest": ("chest",),
             "neck": ("upperChest", "chest", "spine"), "head": ("neck", "upperChest", "chest", "spine"),
             "jaw": ("head",), "leftEye": ("head",), "rightEye": ("head",)}
    for side in ("left", "right"):
        torso[f"{side}UpperLeg"] = ("hips",)
        torso[f"{side}LowerLeg"] = (f"{side}UpperLeg",)
        torso[f"{side}Foot"] = (f"{side}LowerLeg",)
        torso[f"{side}Toes"] = (f"{side}Foot",)
        torso[f"{side}Shoulder"] = ("upperChest", "chest", "spine")
        torso[f"{side}UpperArm"] = (f"{side}Shoulder", "upperChest", "chest", "spine")
        torso[f"{side}LowerArm"] = (f"{side}UpperArm",)
        torso[f"{side}Hand"] = (f"{side}LowerArm",)
        for finger, parts in (("Thumb", ("Metacarpal", "Proximal", "Distal")),
                              *((f, ("Proximal", "Intermediate", "Distal")) for f in ("Index", "Middle", "Ring", "Little"))):
            above = f"{side}Hand"
            for part in parts:
                torso[f"{side}{finger}{part}"] = (above,)
                above = f"{side}{finger}{part}"
    return torso


#: VRM bone -> parent bones, nearest first; a bone whose list is a single bone other than hips,
#: head or a hand needs that parent (chest for upperChest, the previous finger bone).
VRM_PARENTS = _vrm_parents()


@dataclass(frozen=True)
class VrmMeta:
    """VRMC_vrm.meta: name and authors (at least one non-empty) are required; the licence fields
    default to the specification's defaults. Content permissions (violent, sexual, political or
    religious, antisocial or hateful usage) are always written as not allowed."""

    name: str
    authors: tuple[str, ...] = ("Unknown",)
    version: str | None = None
    copyright_information: str | None = None
    contact_information: str | None = None
    avatar_permission: str = "onlyAuthor"
    commercial_usage: str = "personalNonProfit"
    credit_notation: str = "required"
    allow_redistribution: bool = False
    modification: str = "prohibited"
    other_license_url: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "authors", tuple(str(a) for a in self.authors))
        if not str(self.name).strip():
            raise DriveValueError("a VRM model needs a name")
        if not any(a.strip() for a in self.authors):
            raise DriveValueError("a VRM model needs at least one non-empty author")
        for value, allowed, what in ((self.avatar_permission, AVATAR_PERMISSIONS, "avatar permission"),
                                     (self.commercial_usage, COMMERCIAL_USAGES, "commercial usage"),
                                     (self.credit_notation, CREDIT_NOTATIONS, "credit notation"),
                                     (self.modification, MODIFICATIONS, "modification")):
            if value not in allowed:
                raise DriveValueError(f"VRM {what} {value!r} is not one of {', '.join(allowed)}")

    def document(self) -> dict:
        doc = {"name": str(self.name), "authors": [a for a in self.authors if a.strip()], "licenseUrl": LICENSE_URL,
               "avatarPermission": self.avatar_permission, "allowExcessivelyViolentUsage": False,
               "allowExcessivelySexualUsage": False, "commercialUsage": self.commercial_usage,
               "allowPoliticalOrReligiousUsage": False, "allowAntisocialOrHateUsage": False,
               "creditNotation": self.credit_notation, "allowRedistribution": bool(self.allow_redistribution),
               "modification": self.modification}
        for key, value in (("version", self.version), ("copyrightInformation", self.copyright_information),
                           ("contactInformation", self.contact_information), ("otherLicenseUrl", self.other_license_url)):
            if value:
                doc[key] = str(value)
        return doc


@dataclass(frozen=True, eq=False)
class PartMaterial:
    """How one part of the mesh is coloured. factor: (4,) RGBA in [0, 1]; texture: (H, W, 4)
    uint8 or None, sampled at uv: (V, 2) float per vertex of the part (glTF convention: (0, 0)
    is the image's top-left corner) with wrap (wrapS, wrapT) glTF sampler modes; vertex_rgba:
    (V, 4) in [0, 1] or None."""

    factor: np.ndarray
    texture: np.ndarray | None = None
    uv: np.ndarray | None = None
    wrap: tuple[int, int] = (10497, 10497)
    vertex_rgba: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MeshPart:
    """A run of the mesh: vertices [vertex_start, vertex_start + vertex_count) and the next
    face_count faces (parts list faces in order), coloured by `material`."""

    vertex_start: int
    vertex_count: int
    face_count: int
    material: PartMaterial = field(default_factory=lambda: _surface_material(None))


@dataclass(frozen=True, eq=False)
class SpringCollider:
    """A body collider: joint index, offset and tail (3,) in the joint's frame (equal for a
    sphere), radius in metres."""

    joint: int
    offset: np.ndarray
    tail: np.ndarray
    radius: float


@dataclass(frozen=True, eq=False)
class SpringChain:
    """A simulated chain: name, joint indices root to tip (each the parent of the next), its
    SpringParams, and tail (3,): the offset of the last joint's virtual tail from that joint."""

    name: str
    joints: tuple[int, ...]
    params: SpringParams
    tail: np.ndarray


def _surface_material(s: SurfaceColour | None) -> PartMaterial:
    """The PartMaterial of a glTF primitive's SurfaceColour (None: light grey)."""
    if s is None:
        return PartMaterial(np.array([0.8, 0.8, 0.8, 1.0]))
    return PartMaterial(s.factor, s.texture, s.uv, s.wrap, s.vertex_rgba)


def _part_material(part) -> PartMaterial:
    """The PartMaterial of a `drive_core.io.mesh` part (its surface colour, texture, vertex,
    face or flat colour; face colours are averaged into the factor)."""
    if part.surface is not None:
        return _surface_material(part.surface)
    if part.texture is not None:  # trimesh's uv has v up
        uv = np.stack([part.uv[:, 0], 1.0 - part.uv[:, 1]], axis=1)
        return PartMaterial(np.asarray(part.factor, dtype=np.float64), part.texture, uv)
    if part.vertex_rgb is not None:
        return PartMaterial(np.ones(4), vertex_rgba=np.concatenate([part.vertex_rgb, np.ones((len(part.vertex_rgb), 1))], 1))
    rgb = np.mean(part.face_rgb, axis=0) if part.face_rgb is not None else np.asarray(part.rgb, dtype=np.float64)
    return PartMaterial(np.append(rgb, 1.0))


def mesh_parts(path: str | os.PathLike, vertex_count: int, face_count: int) -> list[MeshPart]:
    """The parts of the mesh file at `path` with their materials, in the order
    `drive_core.io.mesh.mesh_to_gaussians` lists its vertices and faces (`vertex_count`,
    `face_count`: those totals, checked). A skinned glTF/GLB/VRM file's parts are its triangle
    primitives as the importer reads them, coloured from the file's materials; other files are
    read by trimesh."""
    rigged = _skinned_file(os.fspath(path))
    if rigged is not None:
        rigged, doc = rigged
        triangles = sorted((p for p in rigged.parts if p.face_count), key=lambda p: p.face_start)
        colours = primitive_colours(doc, [(p.mesh, p.primitive, p.vertex_count) for p in triangles])
        parts = [MeshPart(p.vertex_start, p.vertex_count, p.face_count, _surface_material(c))
                 for p, c in zip(triangles, colours)]
    else:
        source = _parts(_load_scene(os.fspath(path), os.fspath(path)))
        starts = np.cumsum([0] + [len(p.vertices) for p in source])
        parts = [MeshPart(int(a), len(p.vertices), len(p.faces), _part_material(p)) for p, a in zip(source, starts)]
    if sum(p.face_count for p in parts) != face_count or max(p.vertex_start + p.vertex_count for p in parts) > vertex_count:
        raise DriveValueError(f"{os.fspath(path)}: the file's parts do not cover its {vertex_count} vertices and "
                              f"{face_count} faces")
    return parts


def humanoid_bones(skeleton: Skeleton) -> dict[str, int]:
    """VRM bone name -> joint index for every joint whose VRoid name has a VRM 1.0 bone. Raises
    DriveValueError naming the required bones the skeleton lacks, a bone whose needed parent is
    missing, or one that does not lie below its nearest VRM parent."""
    vroid_of = dict(zip(VRM_PARENTS, vrm_names(list(VRM_PARENTS), dict(enumerate(VRM_PARENTS)), 1)))
    index = {name: j for j, name in enumerate(skeleton.names)}
    bones = {bone: index[vroid] for bone, vroid in vroid_of.items() if vroid in index}
    missing = [b for b in REQUIRED_BONES if b not in bones]
    if missing:
        raise DriveValueError(f"the rig lacks the required VRM humanoid bones {', '.join(missing)} "
                              f"(their joints {', '.join(vroid_of[b] for b in missing)})")
    for bone, joint in bones.items():
        parents = VRM_PARENTS[bone]
        above = next((p for p in parents if p in bones), None)
        if above is None:
            if parents:
                raise DriveValueError(f"VRM bone {bone} needs its parent bone {parents[0]}, which the rig lacks")
            continue
        j = int(skeleton.parents[joint])
        while j >= 0 and j != bones[above]:
            j = int(skeleton.parents[j])
        if j < 0:
            raise DriveValueError(f"VRM bone {bone} ({skeleton.names[joint]}) does not lie below its parent bone "
                                  f"{above} ({skeleton.names[bones[above]]})")
    return bones


def _png(texture: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(texture, dtype=np.uint8), "RGBA").save(buffer, format="PNG")
    return buffer.getvalue()


def _materials(doc: dict, out: Binary, parts: list[MeshPart], vertex_count: int) -> None:
    """One unlit material per part on the mesh's primitives, with TEXCOORD_0 / COLOR_0 shared by all."""
    textured = [p for p in parts if p.material.texture is not None]
    coloured = [p for p in parts if p.material.vertex_rgba is not None]
    shared = {}
    if textured:
        uv = np.zeros((vertex_count, 2), dtype=np.float32)
        for p in textured:
            uv[p.vertex_start:p.vertex_start + p.vertex_count] = p.material.uv
        shared["TEXCOORD_0"] = out.add(uv, FLOAT, ARRAY_BUFFER)
    if coloured:
        rgba = np.ones((vertex_count, 4), dtype=np.float32)
        for p in coloured:
            rgba[p.vertex_start:p.vertex_start + p.vertex_count] = p.material.vertex_rgba
        shared["COLOR_0"] = out.add(np.clip(rgba, 0.0, 1.0), FLOAT, ARRAY_BUFFER)
    images: dict[int, int] = {}  # id of a texture array -> image index (parts often share one)
    samplers: dict[tuple[int, int], int] = {}
    materials, textures = [], []
    for primitive, part in zip(doc["meshes"][0]["primitives"], parts):
        primitive["attributes"] = {**primitive["attributes"], **shared}
        m = part.material
        pbr = {"baseColorFactor": [float(v) for v in np.clip(m.factor, 0.0, 1.0)], "metallicFactor": 0.0,
               "roughnessFactor": 1.0}
        if m.texture is not None:
            if id(m.texture) not in images:
                images[id(m.texture)] = len(images)
                doc.setdefault("images", []).append({"bufferView": out.add_bytes(_png(m.texture)),
                                                     "mimeType": "image/png"})
            wrap = tuple(int(w) for w in m.wrap)
            if wrap not in samplers:
                samplers[wrap] = len(samplers)
                doc.setdefault("samplers", []).append({"wrapS": wrap[0], "wrapT": wrap[1]})
            textures.append({"source": images[id(m.texture)], "sampler": samplers[wrap]})
            pbr["baseColorTexture"] = {"index": len(textures) - 1}
        primitive["material"] = len(materials)
        materials.append({"name": f"part{len(materials)}", "pbrMetallicRoughness": pbr,
                          "alphaMode": "BLEND" if m.factor[3] < 1 else "OPAQUE", "extensions": {UNLIT: {}}})
    doc["materials"] = materials
    if textures:
        doc["textures"] = textures


def _spring_bone(doc: dict, skeleton: Skeleton, springs: list[SpringChain], colliders: list[SpringCollider]) -> dict:
    """The VRMC_springBone object; appends each chain's tail node to doc["nodes"]."""
    nodes = doc["nodes"]
    shapes = []
    for c in colliders:
        offset, tail = (np.asarray(v, dtype=np.float64) for v in (c.offset, c.tail))
        shape = ({"sphere": {"offset": offset.tolist(), "radius": float(c.radius)}} if np.allclose(offset, tail)
                 else {"capsule": {"offset": offset.tolist(), "radius": float(c.radius), "tail": tail.tolist()}})
        shapes.append({"node": int(c.joint), "shape": shape})
    out = {"specVersion": "1.0", "colliders": shapes}
    if shapes:
        out["colliderGroups"] = [{"name": "body", "colliders": list(range(len(shapes)))}]
    chains = []
    for chain in springs:
        if any(skeleton.parents[b] != a for a, b in zip(chain.joints, chain.joints[1:])):
            raise DriveValueError(f"spring chain {chain.name}: each joint must be the parent of the next")
        last = chain.joints[-1]
        nodes.append({"name": f"{skeleton.names[last]}_tail", "translation": [float(v) for v in chain.tail]})
        nodes[last].setdefault("children", []).append(len(nodes) - 1)
        p = chain.params
        values = {"hitRadius": p.hit_radius, "stiffness": p.stiffness, "gravityPower": p.gravity_power,
                  "gravityDir": list(p.gravity_dir), "dragForce": p.drag}
        joints = [{"node": int(j), **values} for j in chain.joints] + [{"node": len(nodes) - 1, **values}]
        spring = {"name": chain.name, "joints": joints}
        if shapes:
            spring["colliderGroups"] = [0]
        chains.append(spring)
    if chains:
        out["springs"] = chains
    return out


def vrm_bytes(vertices: np.ndarray, faces: np.ndarray, skeleton: Skeleton, skin: SkinWeights, meta: VrmMeta,
              parts: list[MeshPart] | None = None, springs: list[SpringChain] = (),
              colliders: list[SpringCollider] = ()) -> bytes:
    """The VRM 1.0 bytes of a mesh (vertices (V, 3) metres, +Y up, facing +Z; faces (F, 3))
    skinned by `skin` to `skeleton`. parts: the mesh's parts in order (default: one grey part);
    springs and colliders: VRMC_springBone's (see the module docstring)."""
    vertices = np.asarray(vertices, dtype=np.float32)
    parts = list(parts) if parts else [MeshPart(0, len(vertices), len(faces))]
    bones = humanoid_bones(skeleton)
    doc, out = rigged_document(skeleton, skin, mesh=(vertices, faces), parts=[p.face_count for p in parts])
    _materials(doc, out, parts, len(vertices))
    doc["extensionsUsed"] = ["VRMC_vrm", "VRMC_springBone", UNLIT]
    doc["extensions"] = {
        "VRMC_vrm": {"specVersion": "1.0", "meta": meta.document(),
                     "humanoid": {"humanBones": {bone: {"node": int(j)} for bone, j in bones.items()}}},
        "VRMC_springBone": _spring_bone(doc, skeleton, list(springs), list(colliders)),
    }
    return glb_bytes(doc, out)


def write_vrm(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray, skeleton: Skeleton,
              skin: SkinWeights, meta: VrmMeta, parts: list[MeshPart] | None = None,
              springs: list[SpringChain] = (), colliders: list[SpringCollider] = ()) -> None:
    """`vrm_bytes` written to `path` atomically."""
    write_atomic(path, [vrm_bytes(vertices, faces, skeleton, skin, meta, parts, springs, colliders)])

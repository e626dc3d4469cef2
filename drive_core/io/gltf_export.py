"""Rigged glTF 2.0 binary (.glb) export: splats or a mesh, a skin, and optionally an animation.

The skeleton becomes a glTF skin: one node per joint, nested as the rig's parents, translated by
its rest offset from its parent (the root: its rest position), with no rotation (rig joints rest
in the world frame, `animation/pose.py`); inverseBindMatrices are the inverses of the joints' rest
world matrices, T(-rest). The skinned node sits at the scene root without a transform, as glTF
requires. A Motion over the rig's joints becomes one animation: a rotation channel per joint
(local rotations are already relative to an identity rest) and a translation channel on the root,
sharing one time accessor (with min/max).

Splats are a POINTS primitive following KHR_gaussian_splatting (review draft): POSITION, COLOR_0
(diffuse RGB from the DC term and opacity as alpha, the fallback colour), and the extension's
attributes `KHR_gaussian_splatting:SCALE` (linear scales, VEC3), `:ROTATION` (unit quaternion
x, y, z, w), `:OPACITY` (activated, SCALAR) and `:SH_DEGREE_l_COEF_n` (VEC3 per coefficient, in
the file's band order), plus JOINTS_0 / WEIGHTS_0. A mesh is a TRIANGLES primitive with
POSITION, NORMAL (area-weighted vertex normals), JOINTS_0 / WEIGHTS_0.
"""

from __future__ import annotations

import json
import os
import struct
from typing import Sequence

import numpy as np

from drive_core.motion import Motion
from drive_core.pose import rest_offsets
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.atomic import write_atomic
from drive_core.rig import SkinWeights
from drive_core.sh import SH_C0
from drive_core.skeleton import Skeleton

EXTENSION = "KHR_gaussian_splatting"
FLOAT, USHORT, UINT = 5126, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
_POINTS, _TRIANGLES = 0, 4
_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
_DTYPES = {FLOAT: np.dtype("<f4"), USHORT: np.dtype("<u2"), UINT: np.dtype("<u4")}


class Binary:
    """Accessors and buffer views over one growing BIN chunk."""

    def __init__(self):
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, component: int, target: int | None = None, bounds: bool = False) -> int:
        """Append `array` (N,) or (N, C) (C in 2, 3, 4, 16) as one accessor; returns its index."""
        data = np.ascontiguousarray(array, dtype=_DTYPES[component])
        width = 1 if data.ndim == 1 else data.shape[1]
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": data.nbytes}
        if target is not None:
            view["target"] = target
        self.blob.extend(data.tobytes())
        self.views.append(view)
        accessor = {"bufferView": len(self.views) - 1, "componentType": component, "count": int(len(data)),
                    "type": _TYPES[width]}
        if bounds:
            flat = data.reshape(len(data), width).astype(np.float64)
            accessor["min"] = [float(v) for v in flat.min(axis=0)]
            accessor["max"] = [float(v) for v in flat.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def add_bytes(self, data: bytes) -> int:
        """Append raw bytes (an image) as one buffer view; returns its index."""
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        self.views.append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)})
        self.blob.extend(data)
        return len(self.views) - 1


def _skin_attributes(out: Binary, skin: SkinWeights) -> dict:
    """JOINTS_0 (unsigned short) and WEIGHTS_0 (float, rows renormalised in float64); unused slots
    get joint 0 and weight 0."""
    weight = skin.joint_weight.astype(np.float64)
    weight /= weight.sum(axis=1, keepdims=True)
    index = np.where(weight > 0, skin.joint_index, 0)
    return {"JOINTS_0": out.add(index, USHORT, ARRAY_BUFFER), "WEIGHTS_0": out.add(weight, FLOAT, ARRAY_BUFFER)}


def _splat_primitive(out: Binary, g: Gaussians) -> dict:
    quats = g.unit_quats.astype(np.float64)
    rgba = np.concatenate([np.clip(g.sh[:, 0] * SH_C0 + 0.5, 0.0, 1.0), g.opacities[:, None]], axis=1)
    attributes = {
        "POSITION": out.add(g.means, FLOAT, ARRAY_BUFFER, bounds=True),
        "COLOR_0": out.add(rgba, FLOAT, ARRAY_BUFFER),
        f"{EXTENSION}:SCALE": out.add(np.minimum(g.scales, np.finfo(np.float32).max), FLOAT, ARRAY_BUFFER),
        f"{EXTENSION}:ROTATION": out.add(quats[:, [1, 2, 3, 0]], FLOAT, ARRAY_BUFFER),
        f"{EXTENSION}:OPACITY": out.add(g.opacities, FLOAT, ARRAY_BUFFER),
    }
    for degree in range(g.sh_degree + 1):
        for n in range(2 * degree + 1):
            attributes[f"{EXTENSION}:SH_DEGREE_{degree}_COEF_{n}"] = out.add(
                g.sh[:, degree * degree + n], FLOAT, ARRAY_BUFFER)
    return {"attributes": attributes, "mode": _POINTS,
            "extensions": {EXTENSION: {"kernel": "ellipse", "colorSpace": "srgb_rec709_display"}}}


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float32 unit area-weighted vertex normals; +Y for vertices on no (or only degenerate)
    faces. vertices: (V, 3); faces: (F, 3) int."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals = np.zeros_like(v)
    for corner in range(3):
        np.add.at(normals, f[:, corner], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 1e-20, normals / np.maximum(length, 1e-300), [0.0, 1.0, 0.0]).astype(np.float32)


def _mesh_primitives(out: Binary, vertices: np.ndarray, faces: np.ndarray, parts: Sequence[int] | None) -> list[dict]:
    """TRIANGLES primitives sharing one set of vertex attributes: one for all faces, or with
    `parts` (face counts summing to F) one per consecutive run of faces."""
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or (len(faces) and (faces.min() < 0 or faces.max() >= len(vertices))):
        raise DriveValueError(f"faces must be (F, 3) indices into {len(vertices)} vertices")
    parts = [len(faces)] if parts is None else [int(n) for n in parts]
    if sum(parts) != len(faces) or min(parts, default=0) < 1:
        raise DriveValueError(f"mesh parts must be positive face counts summing to {len(faces)}, got {parts}")
    attributes = {"POSITION": out.add(vertices, FLOAT, ARRAY_BUFFER, bounds=True),
                  "NORMAL": out.add(vertex_normals(vertices, faces), FLOAT, ARRAY_BUFFER)}
    starts = np.cumsum([0] + parts)
    return [{"attributes": attributes, "mode": _TRIANGLES,
             "indices": out.add(faces[a:b].reshape(-1), UINT, ELEMENT_ARRAY_BUFFER)}
            for a, b in zip(starts[:-1], starts[1:])]


def _animation(out: Binary, motion: Motion, skeleton: Skeleton) -> dict:
    if motion.joint_names != skeleton.names:
        raise DriveValueError("the motion's joints are not the rig's joints (retarget it first)")
    times = out.add(np.arange(motion.frame_count) / motion.fps, FLOAT, bounds=True)
    samplers, channels = [], []

    def channel(node: int, path: str, values: np.ndarray) -> None:
        samplers.append({"input": times, "output": out.add(values, FLOAT), "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})

    rotations = motion.rotations.astype(np.float64)
    rotations /= np.linalg.norm(rotations, axis=-1, keepdims=True)
    for j in range(len(skeleton)):
        channel(j, "rotation", rotations[:, j][:, [1, 2, 3, 0]])
    channel(0, "translation", motion.root_translation)
    return {"name": "motion", "samplers": samplers, "channels": channels}


def rigged_document(skeleton: Skeleton, skin: SkinWeights, gaussians: Gaussians | None = None,
                    mesh: tuple[np.ndarray, np.ndarray] | None = None, motion: Motion | None = None,
                    parts: Sequence[int] | None = None) -> tuple[dict, Binary]:
    """The glTF JSON and BIN chunk of a rigged character: `gaussians` (N splats) or `mesh`
    (vertices (V, 3), faces (F, 3)), skinned by `skin` (one row per splat or vertex) to
    `skeleton`, and with `motion` (a Motion over the skeleton's joints) an animation. Nodes
    0..J-1 are the joints, node J the skinned mesh; with `parts` (face counts) the mesh has one
    primitive per run of faces, all sharing the vertex attributes. Writers of formats built on
    glTF (VRM) add to both before `glb_bytes`."""
    if (gaussians is None) == (mesh is None):
        raise DriveValueError("rigged_glb needs exactly one of gaussians and mesh")
    count = len(gaussians) if gaussians is not None else len(mesh[0])
    if len(skin) != count:
        raise DriveValueError(f"the skin has {len(skin)} rows but the character has {count} elements")
    if len(skin) and skin.joint_index.max() >= len(skeleton):
        raise DriveValueError(f"the skin uses joint {skin.joint_index.max()} of a {len(skeleton)}-joint skeleton")
    if len(skeleton) > 65535:
        raise DriveValueError("glTF JOINTS_0 as unsigned short holds at most 65535 joints")
    out = Binary()
    joints = len(skeleton)
    nodes = [{"name": name, "translation": [float(v) for v in offset]}
             for name, offset in zip(skeleton.names, rest_offsets(skeleton))]
    for j, parent in enumerate(skeleton.parents):
        if parent >= 0:
            nodes[parent].setdefault("children", []).append(j)
    inverse_bind = np.tile(np.eye(4), (joints, 1, 1))
    inverse_bind[:, :3, 3] = -skeleton.positions.astype(np.float64)
    skin_json = {"joints": list(range(joints)), "skeleton": int(np.flatnonzero(skeleton.parents < 0)[0]),
                 "inverseBindMatrices": out.add(inverse_bind.transpose(0, 2, 1).reshape(joints, 16), FLOAT)}
    if gaussians is not None:
        primitives = [_splat_primitive(out, gaussians)]
    else:
        primitives = _mesh_primitives(out, np.asarray(mesh[0], dtype=np.float32), mesh[1], parts)
    skinning = _skin_attributes(out, skin)
    for primitive in primitives:
        primitive["attributes"] = {**primitive["attributes"], **skinning}
    nodes.append({"name": "character", "mesh": 0, "skin": 0})
    doc = {
        "asset": {"version": "2.0", "generator": "DRiVE Studio"},
        "scene": 0,
        "scenes": [{"nodes": [int(j) for j in np.flatnonzero(skeleton.parents < 0)] + [joints]}],
        "nodes": nodes,
        "meshes": [{"name": "character", "primitives": primitives}],
        "skins": [skin_json],
    }
    if gaussians is not None:
        doc["extensionsUsed"] = [EXTENSION]
    if motion is not None:
        doc["animations"] = [_animation(out, motion, skeleton)]
    return doc, out


def rigged_glb(skeleton: Skeleton, skin: SkinWeights, gaussians: Gaussians | None = None,
               mesh: tuple[np.ndarray, np.ndarray] | None = None, motion: Motion | None = None) -> bytes:
    """The GLB bytes of `rigged_document`."""
    return glb_bytes(*rigged_document(skeleton, skin, gaussians, mesh, motion))


def glb_bytes(doc: dict, out: Binary) -> bytes:
    """A GLB container of `doc` (its accessors, bufferViews and one buffer taken from `out`):
    12-byte header, JSON chunk (space padded), BIN chunk (zero padded)."""
    blob = bytes(out.blob) + b"\0" * (-len(out.blob) % 4)
    doc = {**doc, "accessors": out.accessors, "bufferViews": out.views, "buffers": [{"byteLength": len(blob)}]}
    text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def write_rigged_glb(path: str | os.PathLike, skeleton: Skeleton, skin: SkinWeights, gaussians: Gaussians | None = None,
                     mesh: tuple[np.ndarray, np.ndarray] | None = None, motion: Motion | None = None) -> None:
    """`rigged_glb` written to `path` atomically."""
    write_atomic(path, [rigged_glb(skeleton, skin, gaussians, mesh, motion)])

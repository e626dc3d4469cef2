"""Tiny skinned glTF documents built in the tests (with pygltflib), with known joints and weights.

A 3-joint chain root -> mid -> tip under an `Armature` node, and a ladder of 10 vertices
(5 rungs up the chain) skinned to it. Variants: weights as floats or normalised bytes, a
second JOINTS_1/WEIGHTS_1 set, a bind space that differs from the world frame, no inverse
bind matrices; containers GLB, .gltf with an embedded data URI, .gltf with an external .bin.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pygltflib

ARMATURE_OFFSET = np.array([0.5, 0.0, -0.25])
JOINT_WORLD = ARMATURE_OFFSET + np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.0]])
# vertices (world, at the bind pose): two columns at x = ±0.1 around the chain, rungs at y = 0, 0.5 .. 2
VERTICES = ARMATURE_OFFSET + np.array([[x, y, 0.0] for y in (0.0, 0.5, 1.0, 1.5, 2.0) for x in (-0.1, 0.1)])
FACES = np.array([[2 * r + a, 2 * r + b, 2 * r + c] for r in range(4) for a, b, c in ((0, 1, 3), (0, 3, 2))])
# dense weights (10, 3) over root, mid, tip by height
_W_BY_RUNG = np.array([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.25, 0.75], [0.0, 0.0, 1.0]])
DENSE_WEIGHTS = np.repeat(_W_BY_RUNG, 2, axis=0)
# the bind space of the "rotated_bind" variant: world = BIND_TO_WORLD @ stored
BIND_TO_WORLD = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])  # Z-up storage


@dataclass(frozen=True)
class Built:
    """document: the glTF JSON; blob: its buffer; vertices: (10, 3) where the importer must put them."""

    document: dict
    blob: bytes
    vertices: np.ndarray


def _pad(data: bytes) -> bytes:
    return data + b"\0" * (-len(data) % 4)


def build(weights: str = "float", two_sets: bool = False, rotated_bind: bool = False, ibm: bool = True,
          second_skin_shift: float | None = None) -> Built:
    """The document (JSON dict) and its binary buffer for one variant. second_skin_shift adds
    an unused skin over (tip, mid) that binds the tip that far along +X from the first skin."""
    raw = VERTICES.copy()
    ibms = np.array([np.linalg.inv(_translation(p)) for p in JOINT_WORLD])
    if rotated_bind:
        raw = VERTICES @ np.linalg.inv(BIND_TO_WORLD)[:3, :3].T
        ibms = ibms @ BIND_TO_WORLD
    expected = VERTICES
    if not ibm:  # identity IBMs: vertices are moved by the blend of their joints' world transforms
        raw = VERTICES - JOINT_WORLD[DENSE_WEIGHTS.argmax(axis=1)]
        expected = raw + DENSE_WEIGHTS @ JOINT_WORLD
    order = np.argsort(-DENSE_WEIGHTS, axis=1, kind="stable")
    joints = np.zeros((10, 4), np.uint8)
    wts = np.zeros((10, 4), np.float32)
    joints[:, :3] = order
    wts[:, :3] = np.take_along_axis(DENSE_WEIGHTS, order, axis=1)
    chunks, views, accessors = [], [], []

    def add(array: np.ndarray, ctype: int, kind: str, normalized: bool = False, target: int | None = None) -> int:
        data = _pad(np.ascontiguousarray(array).tobytes())
        offset = sum(len(c) for c in chunks)
        chunks.append(data)
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(np.ascontiguousarray(array).tobytes()),
                      **({"target": target} if target else {})})
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": len(array), "type": kind}
        if normalized:
            acc["normalized"] = True
        if kind == "VEC3" and ctype == 5126:
            acc["min"], acc["max"] = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    attributes = {"POSITION": add(raw.astype(np.float32), 5126, "VEC3", target=34962)}
    if two_sets:  # split each row over two sets: slot 0 in set 0, slots 1-2 in set 1
        j0, w0 = joints.copy(), wts.copy()
        j0[:, 1:], w0[:, 1:] = 0, 0
        j1, w1 = np.roll(joints, -1, axis=1), np.roll(wts, -1, axis=1)
        j1[:, 2:], w1[:, 2:] = 0, 0
        attributes |= {"JOINTS_0": add(j0, 5121, "VEC4"), "WEIGHTS_0": add(w0, 5126, "VEC4"),
                       "JOINTS_1": add(j1, 5121, "VEC4"), "WEIGHTS_1": add(w1, 5126, "VEC4")}
    elif weights == "ubyte":
        q = np.round(wts * 255).astype(np.uint8)
        attributes |= {"JOINTS_0": add(joints, 5121, "VEC4"), "WEIGHTS_0": add(q, 5121, "VEC4", normalized=True)}
    else:
        attributes |= {"JOINTS_0": add(joints, 5121, "VEC4"), "WEIGHTS_0": add(wts, 5126, "VEC4")}
    indices = add(FACES.astype(np.uint16).reshape(-1, 1), 5123, "SCALAR", target=34963)
    skin = {"joints": [2, 3, 4], "name": "rig"}
    if ibm:
        skin["inverseBindMatrices"] = add(ibms.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), 5126, "MAT4")
    skins = [skin]
    if second_skin_shift is not None:
        shifted = np.linalg.inv(_translation(JOINT_WORLD[2] + [second_skin_shift, 0.0, 0.0]))
        second = np.stack([shifted, ibms[1]]).transpose(0, 2, 1).reshape(-1, 16).astype(np.float32)
        skins.append({"joints": [4, 3], "inverseBindMatrices": add(second, 5126, "MAT4")})
    blob = b"".join(chunks)
    doc = {
        "asset": {"version": "2.0", "generator": "drive tests"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "Scene", "children": [1, 5]},
            {"name": "Armature", "translation": ARMATURE_OFFSET.tolist(), "children": [2]},
            {"name": "root", "children": [3]},
            {"name": "mid", "translation": [0.0, 1.0, 0.0], "children": [4]},
            {"name": "tip", "translation": [0.0, 1.0, 0.0]},
            # a skinned mesh node's own transform is ignored by glTF: this offset must not show
            {"name": "Ladder", "mesh": 0, "skin": 0, "translation": [100.0, 0.0, 0.0]},
        ],
        "meshes": [{"name": "ladder", "primitives": [{"attributes": attributes, "indices": indices}]}],
        "skins": skins,
        "accessors": accessors, "bufferViews": views, "buffers": [{"byteLength": len(blob)}],
    }
    return Built(doc, blob, expected)


def _translation(p: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = p
    return m


def write_glb(path: Path, built: Built) -> Path:
    gltf = pygltflib.GLTF2.from_json(json.dumps(built.document))
    gltf.set_binary_blob(built.blob)
    gltf.save_binary(str(path))
    return path


def write_gltf(path: Path, built: Built, embedded: bool) -> Path:
    doc = json.loads(json.dumps(built.document))
    if embedded:
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(built.blob).decode()
    else:
        bin_path = path.with_suffix(".bin")
        bin_path.write_bytes(built.blob)
        doc["buffers"][0]["uri"] = bin_path.name
    path.write_text(json.dumps(doc))
    return path

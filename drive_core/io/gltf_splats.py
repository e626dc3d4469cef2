"""Gaussian splats in glTF 2.0 (.glb, .gltf): POINTS primitives with KHR_gaussian_splatting.

A splat primitive's attributes (one row per splat): POSITION (VEC3), `KHR_gaussian_splatting:`
ROTATION (VEC4 unit quaternion x, y, z, w), SCALE (VEC3 linear standard deviations), OPACITY
(SCALAR, activated) and SH_DEGREE_l_COEF_n (VEC3, the 3DGS coefficient of band l, n = 0..2l);
floats or normalised integers (read through `GltfDocument.accessor`). Without OPACITY or
SH_DEGREE_0_COEF_0, COLOR_0's alpha and RGB (0.5 + C0 * DC) stand in. The SH degree is the
highest band whose coefficients are all present.

Every splat primitive of the default scene's nodes is read; an unskinned node's world transform
is applied (a skinned one is at its bind pose, which glTF says ignores the node transform), and
a file without nodes gives its meshes' splat primitives as they are. Coordinates are the file's.
Writing: one node, one primitive, through `drive_core.io.gltf_export` (the same attributes
`drive export glb` writes, without the skin).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

from drive_core.atomic import write_atomic
from drive_core.errors import DriveFormatError
from drive_core.gaussians import Gaussians
from drive_core.io.gltf import _attributes, _hierarchy, _scene_nodes
from drive_core.io.gltf_document import CHUNK_JSON, GLB_MAGIC, MALFORMED, GltfDocument, read_gltf
from drive_core.io.gltf_export import EXTENSION, Binary, _splat_primitive, glb_bytes
from drive_core.io.ply import check_writable
from drive_core.sh import SH_C0

_PREFIX = f"{EXTENSION}:"


def declares_splats(path: str | os.PathLike) -> bool:
    """Whether the .glb/.gltf/.vrm at `path` lists KHR_gaussian_splatting in extensionsUsed; only
    its JSON is read (a file that cannot be read or parsed gives False: its reader reports it)."""
    try:
        if not Path(path).is_file():
            return False
        with open(path, "rb") as f:
            head = f.read(20)
            if head[:4] == GLB_MAGIC:
                length, kind = struct.unpack_from("<II", head, 12)
                if kind != CHUNK_JSON:
                    return False
                text = f.read(length)
            else:
                text = head + f.read()
        doc = json.loads(text.decode("utf-8"))
    except (OSError, ValueError, struct.error, RecursionError):
        return False
    used = doc.get("extensionsUsed") if isinstance(doc, dict) else None
    return isinstance(used, list) and EXTENSION in used


def splat_primitives(doc: GltfDocument) -> list[tuple[int, int]]:
    """(mesh, primitive) of every primitive carrying the KHR_gaussian_splatting extension."""
    found = []
    for m, mesh in enumerate(doc.gltf.meshes or []):
        for p, primitive in enumerate(mesh.primitives or []):
            if isinstance(primitive.extensions, dict) and EXTENSION in primitive.extensions:
                found.append((m, p))
    return found


def _primitive_gaussians(doc: GltfDocument, m: int, p: int) -> Gaussians:
    primitive = doc.gltf.meshes[m].primitives[p]
    what = f"mesh {m} primitive {p}"
    if primitive.mode not in (None, 0):
        raise doc.fail(f"{what}: a {EXTENSION} primitive must have mode POINTS (0), not {primitive.mode}")
    attrs = _attributes(primitive)
    if "POSITION" not in attrs:
        raise doc.fail(f"{what}: the splat primitive has no POSITION")
    means = doc.accessor(attrs["POSITION"], f"{what} POSITION")
    n = len(means)

    def read(name: str, width: int) -> np.ndarray | None:
        key = name if name == "COLOR_0" else _PREFIX + name
        if key not in attrs:
            return None
        values = doc.accessor(attrs[key], f"{what} {key}")
        if values.shape[0] != n or values.shape[1] not in ((width,) if name != "COLOR_0" else (3, 4)):
            raise doc.fail(f"{what}: {key} has shape {values.shape}, expected ({n}, {width})")
        if not np.all(np.isfinite(values)):
            raise doc.fail(f"{what}: {key} holds NaN or infinite values")
        return values.astype(np.float64)

    if means.shape[1] != 3 or not np.all(np.isfinite(means)):
        raise doc.fail(f"{what}: POSITION must be finite VEC3 values")
    if n == 0:
        raise doc.fail(f"{what}: no splats (POSITION has 0 elements)")
    rotation, scale = read("ROTATION", 4), read("SCALE", 3)
    missing = [name for name, v in (("ROTATION", rotation), ("SCALE", scale)) if v is None]
    if missing:
        raise doc.fail(f"{what}: the splat primitive lacks {', '.join(_PREFIX + k for k in missing)}")
    if np.any(scale < 0):
        raise doc.fail(f"{what}: {_PREFIX}SCALE holds negative scales")
    colour = read("COLOR_0", 4)
    opacity = read("OPACITY", 1)
    if opacity is None:
        if colour is None or colour.shape[1] != 4:
            raise doc.fail(f"{what}: neither {_PREFIX}OPACITY nor an RGBA COLOR_0 gives the opacity")
        opacity = colour[:, 3:]
    bands = []
    for degree in range(4):
        coefs = [read(f"SH_DEGREE_{degree}_COEF_{c}", 3) for c in range(2 * degree + 1)]
        if any(c is None for c in coefs):
            break
        bands += coefs
    if not bands:
        if colour is None:
            raise doc.fail(f"{what}: neither {_PREFIX}SH_DEGREE_0_COEF_0 nor COLOR_0 gives the colour")
        bands = [(colour[:, :3] - 0.5) / SH_C0]
    return Gaussians.from_activated(means=means, scales=scale, rotations=rotation[:, [3, 0, 1, 2]],
                                    opacities=opacity[:, 0], sh=np.stack(bands, axis=1))


def gaussians_from_document(doc: GltfDocument) -> Gaussians:
    """The splats of every KHR_gaussian_splatting primitive of `doc`, placed by their nodes."""
    found = splat_primitives(doc)
    if not found:
        raise doc.fail(f"no {EXTENSION} primitive in the file")
    try:
        parts = []
        if doc.gltf.nodes:
            parent, world = _hierarchy(doc)
            inside = _scene_nodes(doc, parent)
            for i, node in enumerate(doc.gltf.nodes):
                if node.mesh is None or not inside[i]:
                    continue
                doc.item(doc.gltf.meshes, node.mesh, f"node {i} mesh")
                for m, p in found:
                    if m == node.mesh:
                        g = _primitive_gaussians(doc, m, p)
                        parts.append(g if node.skin is not None or np.allclose(world[i], np.eye(4))
                                     else g.transformed(world[i]))
        if not parts:
            parts = [_primitive_gaussians(doc, m, p) for m, p in found]
        return Gaussians.concat(parts)
    except DriveFormatError:
        raise
    except MALFORMED as exc:
        raise doc.fail(f"malformed splat primitive: {type(exc).__name__}: {exc}") from None


def read_gltf_splats(path: str | os.PathLike) -> Gaussians:
    """Read the KHR_gaussian_splatting splats of a .glb/.gltf file."""
    return gaussians_from_document(read_gltf(path))


def splat_glb(g: Gaussians) -> bytes:
    """The GLB bytes of `g` alone: one node holding one KHR_gaussian_splatting primitive."""
    check_writable(g)
    out = Binary()
    primitive = _splat_primitive(out, g)
    doc = {"asset": {"version": "2.0", "generator": "DRiVE Studio"}, "extensionsUsed": [EXTENSION],
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"name": "splats", "mesh": 0}],
           "meshes": [{"name": "splats", "primitives": [primitive]}]}
    return glb_bytes(doc, out)


def write_gltf_splats(path: str | os.PathLike, g: Gaussians) -> None:
    """Write `g` as a .glb with one KHR_gaussian_splatting primitive, atomically."""
    write_atomic(path, [splat_glb(g)])

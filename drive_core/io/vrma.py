"""VRM Animation (.vrma) files, `VRMC_vrm_animation`: humanoid bone tracks read as a `Motion`.

A .vrma is a glTF binary whose `extensions.VRMC_vrm_animation.humanoid.humanBones` names the
node of each VRM humanoid bone (`hips` required; `leftEye`/`rightEye` carry no tracks and are
left out), whose nodes at rest stand in the VRM T-pose, and whose first animation moves those
bones: rotations on any of them, a translation on the hips only.

The Motion's joints are the humanoid bones the file has, named by their VRM bone names (the
retargeter's `vrm` table), parents before children; a bone's parent is its nearest ancestor node
that is a bone (`hips` must be the ancestor of every other bone). The rest pose is the file's
T-pose in model space (the scene's world frame): offsets are the rest world positions of each
bone minus its parent's. Node rest rotations are allowed, so a track is turned into a rotation
relative to that rest pose the way the specification's note on pose compatibility describes: with
each node's animated world rotation G(t) (all nodes' tracks applied, rotation part only) and
rest world rotation W, a bone's world change is D(t) = G(t) · Wᵀ and its Motion rotation is
D_parent(t)ᵀ · D(t) (the hips: D(t) itself). The root translation is the hips' animated world
position; where an animated node between two bones (or a translation track on a bone other than
the hips) moves a bone away from its rest offset, the bone gets per-frame translations
(`Motion.joint_translations`), so the Motion's forward kinematics gives every bone's world
position and rotation change exactly.

Sampling: the clip runs from the earliest to the latest key time of the animation, at the rate
the keys are spaced (`key_rate`); channels are interpolated as glTF says (LINEAR: slerp for
rotations, lerp for translations; STEP; CUBICSPLINE: Hermite with the file's tangents, rotations
renormalised). Scale and weights channels and nodes that are not bones only act through the
world transforms. Anything malformed raises DriveFormatError naming the file.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io.gltf import _hierarchy, _local_matrix
from drive_core.io.gltf_document import MALFORMED, GltfDocument, read_gltf
from drive_core.io.vrm_export import VRM_PARENTS
from drive_core.motion import Motion, _slerp
from drive_core.rotation import matrix_to_quat, normalize_quats, polar_rotations, quat_to_matrix

EXTENSION = "VRMC_vrm_animation"
#: Key spacings are rounded to a whole frame rate in this range (frames per second).
RATE_RANGE = (1, 240)
#: A rate used when every channel has a single key.
SINGLE_KEY_FPS = 30.0
#: A bone whose distance from its parent (in the parent's frame) strays further than this from
#: the rest offset in some frame (an animated node between them) gets per-frame translations.
SAME_AS_OFFSET_M = 1e-5
_LOOK_BONES = ("leftEye", "rightEye")
_WIDTH = {"rotation": 4, "translation": 3, "scale": 3}


def key_rate(times: list[np.ndarray]) -> float:
    """Frames per second of key times (K,) arrays: 1 / the median positive key spacing, rounded
    to a whole rate in RATE_RANGE (SINGLE_KEY_FPS without any spacing)."""
    steps = np.concatenate([np.diff(t) for t in times] + [np.zeros(0)])
    steps = steps[steps > 1e-6]
    if not len(steps):
        return SINGLE_KEY_FPS
    return float(np.clip(np.round(1.0 / np.median(steps)), *RATE_RANGE))


def _bones(doc: GltfDocument) -> dict[str, int]:
    """VRM bone name -> node index, from the extension (eyes and unknown names left out)."""
    ext = doc.gltf.extensions
    ext = ext.get(EXTENSION) if isinstance(ext, dict) else None
    if not isinstance(ext, dict):
        raise doc.fail(f"not a VRM Animation file (no {EXTENSION} extension)")
    humanoid = ext.get("humanoid")
    bones = humanoid.get("humanBones") if isinstance(humanoid, dict) else None
    if not isinstance(bones, dict):
        raise doc.fail(f"{EXTENSION}.humanoid.humanBones must be an object")
    out: dict[str, int] = {}
    for bone, entry in bones.items():
        node = entry.get("node") if isinstance(entry, dict) else None
        doc.item(doc.gltf.nodes, node, f"humanoid bone {bone!r}")
        if bone in _LOOK_BONES:
            continue
        if bone not in VRM_PARENTS:
            warnings.warn(f"{doc.path}: unknown VRM humanoid bone {bone!r} ignored", stacklevel=3)
            continue
        if node in out.values():
            raise doc.fail(f"humanoid bone {bone!r} uses node {node}, which another bone uses too")
        out[bone] = node
    if "hips" not in out:
        raise doc.fail("the humanoid has no hips bone")
    return out


def _channels(doc: GltfDocument) -> list[tuple[int, str, str, np.ndarray, np.ndarray]]:
    """(node, path, interpolation, times (K,), values (K or 3K, C)) of the first animation's
    rotation, translation and scale channels."""
    animations = doc.gltf.animations or []
    if not animations:
        raise doc.fail("the file has no animation")
    animation = animations[0]
    out = []
    for c, channel in enumerate(animation.channels or []):
        target = channel.target
        path, node = getattr(target, "path", None), getattr(target, "node", None)
        if path not in _WIDTH or node is None:
            continue  # weights, or a channel of some extension
        doc.item(doc.gltf.nodes, node, f"animation channel {c}")
        sampler = doc.item(animation.samplers, channel.sampler, f"animation channel {c} sampler")
        interpolation = sampler.interpolation or "LINEAR"
        if interpolation not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise doc.fail(f"animation channel {c} has unknown interpolation {interpolation!r}")
        times = doc.accessor(sampler.input, f"animation channel {c} input")
        values = doc.accessor(sampler.output, f"animation channel {c} output")
        if times.ndim != 2 or times.shape[1] != 1 or len(times) == 0:
            raise doc.fail(f"animation channel {c}: key times must be a non-empty SCALAR accessor")
        times = times[:, 0]
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
            raise doc.fail(f"animation channel {c}: key times must be finite and increasing")
        keys = len(times) * (3 if interpolation == "CUBICSPLINE" else 1)
        if values.shape != (keys, _WIDTH[path]) or not np.all(np.isfinite(values)):
            raise doc.fail(f"animation channel {c} ({path}): {keys} finite values of {_WIDTH[path]} numbers "
                           f"expected, got shape {values.shape}")
        out.append((int(node), path, interpolation, times, values))
    return out


def _sample(path: str, interpolation: str, times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(F, C) values of one channel at times `at` (F,), held constant outside its keys; rotations
    come back as unit quaternions x, y, z, w."""
    if interpolation == "CUBICSPLINE":
        inn, val, out = values[0::3], values[1::3], values[2::3]
    else:
        val = values
    i1 = np.clip(np.searchsorted(times, at, side="right"), 1, max(len(times) - 1, 1))
    i0 = np.maximum(i1 - 1, 0)
    i1 = np.minimum(i1, len(times) - 1)
    span = times[i1] - times[i0]
    w = np.where(span > 0, np.clip((at - times[i0]) / np.where(span > 0, span, 1.0), 0.0, 1.0), 0.0)[:, None]
    if interpolation == "STEP":
        result = np.where(w >= 1.0, val[i1], val[i0])
    elif interpolation == "CUBICSPLINE":
        w2, w3, dt = w * w, w * w * w, span[:, None]
        result = ((2 * w3 - 3 * w2 + 1) * val[i0] + (w3 - 2 * w2 + w) * dt * out[i0]
                  + (-2 * w3 + 3 * w2) * val[i1] + (w3 - w2) * dt * inn[i1])
    elif path == "rotation":
        wxyz = _slerp(val[i0][:, [3, 0, 1, 2]], val[i1][:, [3, 0, 1, 2]], w)
        return wxyz[:, [1, 2, 3, 0]]
    else:
        result = (1 - w) * val[i0] + w * val[i1]
    if path == "rotation":
        norm = np.linalg.norm(result, axis=1, keepdims=True)
        if np.any(norm < 1e-9):
            raise DriveValueError("a rotation key is a zero quaternion")
        result = result / norm
    return result


def _animated_world(doc: GltfDocument, parent: np.ndarray, rest_local: np.ndarray, channels, at: np.ndarray) -> np.ndarray:
    """(F, N, 4, 4) world matrices of every node at times `at` (F,): rest local transforms with
    the channels' translation, rotation and scale put in place of the rest ones."""
    frames, n = len(at), len(parent)
    local = np.broadcast_to(rest_local, (frames, n, 4, 4)).copy()
    trs: dict[int, dict[str, np.ndarray]] = {}
    for node, path, interpolation, times, values in channels:
        trs.setdefault(node, {})[path] = _sample(path, interpolation, times, values, at)
    for node, parts in trs.items():
        rest = rest_local[node]
        scale = np.linalg.norm(rest[:3, :3], axis=0)
        rotation = polar_rotations(rest[None, :3, :3])[0]
        r = (quat_to_matrix(normalize_quats(parts["rotation"][:, [3, 0, 1, 2]])) if "rotation" in parts
             else np.broadcast_to(rotation, (frames, 3, 3)))
        s = parts["scale"] if "scale" in parts else np.broadcast_to(scale, (frames, 3))
        local[:, node, :3, :3] = r * s[:, None, :]
        local[:, node, :3, 3] = parts["translation"] if "translation" in parts else rest[:3, 3]
    world = np.empty_like(local)
    order = np.argsort([_depth(parent, i) for i in range(n)], kind="stable")
    for i in order:
        world[:, i] = local[:, i] if parent[i] < 0 else world[:, parent[i]] @ local[:, i]
    return world


def _depth(parent: np.ndarray, i: int) -> int:
    depth = 0
    while parent[i] >= 0:
        i, depth = parent[i], depth + 1
    return depth


def _motion(doc: GltfDocument) -> Motion:
    bones = _bones(doc)
    parent, rest_world = _hierarchy(doc)
    channels = _channels(doc)
    if not channels:
        raise doc.fail("the first animation has no rotation or translation channels")
    bone_of = {node: bone for bone, node in bones.items()}
    for node, path, *_ in channels:
        if path == "translation" and bone_of.get(node, "hips") != "hips":
            warnings.warn(f"{doc.path}: a translation track on {bone_of[node]} (VRM Animation allows one on the hips "
                          "only) is kept as that bone's per-frame offset", stacklevel=3)
    start = min(float(c[3][0]) for c in channels)
    end = max(float(c[3][-1]) for c in channels)
    fps = key_rate([c[3] for c in channels])
    at = start + np.arange(int(np.floor((end - start) * fps + 1e-6)) + 1) / fps
    rest_local = np.array([_local_matrix(doc, node, i) for i, node in enumerate(doc.gltf.nodes)]).reshape(-1, 4, 4)
    world = _animated_world(doc, parent, rest_local, channels, at)

    order = sorted(bones, key=lambda b: (_depth(parent, bones[b]), bones[b]))
    joint_of: dict[str, int] = {}
    parents = []
    for bone in order:
        p = int(parent[bones[bone]])
        while p >= 0 and p not in bone_of:
            p = int(parent[p])
        if p < 0 and bone != "hips":
            raise doc.fail(f"humanoid bone {bone!r} does not lie below the hips")
        joint_of[bone] = len(parents)
        parents.append(-1 if p < 0 else joint_of[bone_of[p]])
    if order[0] != "hips":
        raise doc.fail("the hips must be the topmost humanoid bone")
    nodes = [bones[b] for b in order]
    rest_pos = rest_world[nodes, :3, 3]
    offsets = rest_pos - np.where(np.array(parents)[:, None] >= 0, rest_pos[np.maximum(parents, 0)], 0.0)
    rest_rot = polar_rotations(rest_world[nodes, :3, :3])                      # (J, 3, 3)
    change = polar_rotations(world[:, nodes, :3, :3]) @ np.swapaxes(rest_rot, -1, -2)[None]  # (F, J, 3, 3)
    parents = np.array(parents)
    inner = np.flatnonzero(parents >= 0)
    parent_change = np.swapaxes(change[:, parents[inner]], -1, -2)                       # (F, J-1, 3, 3)
    local = change.copy()
    local[:, inner] = parent_change @ change[:, inner]
    pos = world[:, nodes][..., :3, 3]                                                    # (F, J, 3)
    steps = np.einsum("fkij,fkj->fki", parent_change, pos[:, inner] - pos[:, parents[inner]])  # in the parent's frame
    moved = {int(j): steps[:, k] for k, j in enumerate(inner)
             if np.abs(steps[:, k] - offsets[j]).max() > SAME_AS_OFFSET_M}
    return Motion(tuple(order), parents, offsets, matrix_to_quat(local), pos[:, 0], fps, joint_translations=moved)


def read_vrma(path: str | os.PathLike) -> Motion:
    """The humanoid motion of a VRM Animation file (see the module docstring)."""
    doc = read_gltf(path)
    try:
        return _motion(doc)
    except DriveFormatError:
        raise
    except (DriveValueError, *MALFORMED) as exc:
        raise DriveFormatError(path, f"malformed VRM Animation: {exc}") from None

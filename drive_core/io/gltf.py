"""Skinned glTF 2.0 / GLB / VRM characters: the file's own skeleton, skin weights and mesh.

Coordinates ("file coordinates") are the scene's world frame **at the bind pose**:

* A skin's inverse bind matrices (IBMs) map its bind space (where the skinned vertices are
  stored) to each joint's local frame. The bind space is placed in the scene by
  `B = world(joint) @ IBM(joint)`, taken at the skin's root-most joint (at the bind pose every
  joint gives the same B; a file saved in another pose differs only below that root). Joint
  j's rest head is the translation of `B @ inverse(IBM_j)`, and a skinned vertex v is at
  `B @ v`: the mesh node's own transform is ignored, as the glTF specification says for
  skinned meshes. Files whose skins bind the same joint differently are warned about and
  the first skin wins.
* A skin without IBMs (they default to identity) is used at the node pose: joint j is at
  `world(j)` and vertex v at `Σ w_k world(j_k) @ v`.
* Meshes without skinning are placed by their node's world transform and bound rigidly to the
  node's nearest ancestor joint (or to the skeleton's root).

Skins are merged by node (VRoid files carry several). A joint's parent is its nearest
ancestor node that is a joint. All JOINTS_n/WEIGHTS_n sets are read, mapped to the merged
joints, summed per joint, cut to the top 4 and renormalised; vertices whose weights are all
zero (or NaN, as some exporters write them) are bound to their nearest joint (with a warning).
Vertices are listed primitive by primitive, nodes in index order; primitives of one node that
share their vertex attributes share the vertices. Morph targets are ignored (the base shape is the rest shape). Points and
lines keep their vertices but give no faces.

Body joints are renamed to VRoid names and the facing is found as `drive_core.io.humanoid`
describes; `facing_matrix` maps file coordinates to the normalised frame (+Y up, facing +Z).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.io.gltf_document import MALFORMED, GltfDocument
from drive_core.io.humanoid import body_names, facing_matrix
from drive_core.io.rigged_document import read_document
from drive_core.io.vrm_springs import vrm_springs
from drive_core.rig import SkinWeights
from drive_core.skeleton import CORE_BODY_JOINTS, Skeleton
from drive_core.sparse_weights import top4_rows

#: Core body joints a skeleton may lack and still count as humanoid (VRM makes upperChest and the
#: toes optional; game rigs often end the legs at the feet).
OPTIONAL_BODY_JOINTS = ("J_Bip_C_UpperChest", "J_Bip_L_ToeBase", "J_Bip_R_ToeBase")
BIND_TOLERANCE = 1e-3  # joint positions from two skins agree within this fraction of the skeleton size
_TRIANGLE_MODES, _OTHER_MODES = (4, 5, 6), (0, 1, 2, 3)


@dataclass(frozen=True)
class MeshPart:
    """One primitive's place in RiggedMesh: `mesh`/`primitive` indices in the file, and
    its vertex and face ranges [start, start + count) in RiggedMesh.vertices / faces."""

    mesh: int
    primitive: int
    vertex_start: int
    vertex_count: int
    face_start: int
    face_count: int


@dataclass(frozen=True)
class RiggedMesh:
    """A rigged character as the file holds it, in file coordinates (see the module docstring).

    vertices: (V, 3) float32; faces: (F, 3) int64 triangles into vertices; skeleton: the
    file's joints with VRoid names for the body joints found; skin: weights over the
    vertices (skin.points == vertices); body_found: the CORE_BODY_JOINTS found, in that order;
    humanoid: every core body joint found except OPTIONAL_BODY_JOINTS; facing_matrix: (4, 4)
    float32 rotation file -> normalised frame; facing_rule: how it was chosen; naming: the
    source of the body names ("vrm0", "vrm1", "vroid", "mixamo", "fuzzy"); parts: MeshPart
    per primitive; springs: the file's VRM spring settings ({chain's first joint: SpringParams},
    drive_core.io.vrm_springs).
    """

    path: str
    vertices: np.ndarray
    faces: np.ndarray
    skeleton: Skeleton
    skin: SkinWeights
    facing_matrix: np.ndarray
    facing_rule: str
    naming: str
    parts: tuple[MeshPart, ...]
    springs: dict = field(default_factory=dict)

    @property
    def body_found(self) -> tuple[str, ...]:
        names = set(self.skeleton.names)
        return tuple(n for n in CORE_BODY_JOINTS if n in names)

    @property
    def humanoid(self) -> bool:
        return set(CORE_BODY_JOINTS) - set(OPTIONAL_BODY_JOINTS) <= set(self.body_found)


# ----------------------------------------------------------------------------- nodes
def _floats(doc: GltfDocument, value, n: int, what: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise doc.fail(f"{what} must be {n} numbers")
    out = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise doc.fail(f"{what} holds NaN or infinity")
    return out


def _local_matrix(doc: GltfDocument, node, index: int) -> np.ndarray:
    """(4, 4) float64 local transform of a node: `matrix` (column-major) or T·R·S."""
    if node.matrix is not None:
        return _floats(doc, node.matrix, 16, f"node {index} matrix").reshape(4, 4).T
    m = np.eye(4)
    if node.rotation is not None:
        x, y, z, w = _floats(doc, node.rotation, 4, f"node {index} rotation")
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        if norm == 0:
            raise doc.fail(f"node {index} rotation is a zero quaternion")
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    if node.scale is not None:
        m[:3, :3] = m[:3, :3] * _floats(doc, node.scale, 3, f"node {index} scale")
    if node.translation is not None:
        m[:3, 3] = _floats(doc, node.translation, 3, f"node {index} translation")
    return m


def _hierarchy(doc: GltfDocument) -> tuple[np.ndarray, np.ndarray]:
    """parent (N,) int64 (-1 for roots) and world (N, 4, 4) float64 matrices of every node."""
    nodes = doc.gltf.nodes
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, node in enumerate(nodes):
        if not isinstance(node.children or [], list):
            raise doc.fail(f"node {i} children must be a list")
        for c in node.children or []:
            doc.item(nodes, c, f"node {i} child")
            if parent[c] >= 0 or c == i:
                raise doc.fail(f"node {c} has more than one parent (or is its own child)")
            parent[c] = i
    world = np.zeros((len(nodes), 4, 4))
    done = np.zeros(len(nodes), dtype=bool)
    stack = [int(i) for i in np.flatnonzero(parent < 0)]
    while stack:
        i = stack.pop()
        local = _local_matrix(doc, nodes[i], i)
        world[i] = local if parent[i] < 0 else world[parent[i]] @ local
        done[i] = True
        stack.extend(nodes[i].children or [])
    if not done.all():
        raise doc.fail(f"the node hierarchy has a cycle through node {int(np.flatnonzero(~done)[0])}")
    return parent, world


def _depth(parent: np.ndarray) -> np.ndarray:
    depth = np.zeros(len(parent), dtype=np.int64)
    for i in range(len(parent)):
        j = parent[i]
        while j >= 0:
            depth[i] += 1
            j = parent[j]
    return depth


def _scene_nodes(doc: GltfDocument, parent: np.ndarray) -> np.ndarray:
    """(N,) bool: nodes in the default scene (every node when the file has no scenes)."""
    scenes = doc.gltf.scenes
    if not scenes:
        return np.ones(len(parent), dtype=bool)
    scene = doc.item(scenes, doc.gltf.scene if doc.gltf.scene is not None else 0, "the default scene")
    inside = np.zeros(len(parent), dtype=bool)
    for root in scene.nodes or []:
        doc.item(doc.gltf.nodes, root, "a scene root")
        inside[root] = True
    for i in np.argsort(_depth(parent), kind="stable"):  # parents before children
        if parent[i] >= 0 and inside[parent[i]]:
            inside[i] = True
    return inside


# ----------------------------------------------------------------------------- skins
@dataclass(frozen=True)
class _SkinBind:
    """joints: node indices; positions: (n, 3) joint heads in file coordinates; vertex_matrix:
    (n, 4, 4) raw vertex -> file coordinates for a vertex bound to that joint alone (all equal
    with IBMs); reference: the root-most joint; per_joint: True without IBMs (matrices differ)."""

    joints: list[int]
    positions: np.ndarray
    vertex_matrix: np.ndarray
    reference: int
    per_joint: bool


def _skin_bind(doc: GltfDocument, index: int, skin, world: np.ndarray, depth: np.ndarray) -> _SkinBind:
    joints = skin.joints
    if not isinstance(joints, list) or not joints:
        raise doc.fail(f"skin {index} has no joints")
    for j in joints:
        doc.item(doc.gltf.nodes, j, f"skin {index} joint")
    if len(set(joints)) != len(joints):
        raise doc.fail(f"skin {index} lists a joint twice")
    w = world[joints]
    ref = int(np.argmin(depth[joints]))
    if skin.inverseBindMatrices is None:
        return _SkinBind(joints, w[:, :3, 3].copy(), w, ref, True)
    ibm = doc.accessor(skin.inverseBindMatrices, f"skin {index} inverseBindMatrices")
    if ibm.shape[1] != 16 or len(ibm) < len(joints) or not np.all(np.isfinite(ibm)):
        raise doc.fail(f"skin {index} inverseBindMatrices must be {len(joints)} finite MAT4")
    ibm = ibm[: len(joints)].reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major -> row-major
    bind = w[ref] @ ibm[ref]
    try:
        with np.errstate(all="ignore"):
            heads = bind @ np.linalg.inv(ibm)
    except np.linalg.LinAlgError:
        heads = np.full_like(ibm, np.nan)
    if not np.all(np.isfinite(heads)):
        raise doc.fail(f"skin {index} has a singular inverse bind matrix")
    return _SkinBind(joints, heads[:, :3, 3], np.broadcast_to(bind, (len(joints), 4, 4)), ref, False)


def _merge_skins(doc: GltfDocument, binds: list[_SkinBind]) -> tuple[list[int], np.ndarray]:
    """Joint nodes in order of first appearance and their (J, 3) positions (the first skin wins)."""
    position: dict[int, np.ndarray] = {}
    first: dict[int, int] = {}
    for s, bind in enumerate(binds):
        for node, pos in zip(bind.joints, bind.positions):
            position.setdefault(node, pos)
            first.setdefault(node, s)
    nodes = list(position)
    positions = np.array([position[n] for n in nodes])
    tolerance = BIND_TOLERANCE * float(np.ptp(positions, axis=0).max()) + 1e-9
    for s, bind in enumerate(binds):
        gap = np.linalg.norm(bind.positions - np.array([position[n] for n in bind.joints]), axis=1)
        k = int(np.argmax(gap))
        if gap[k] > tolerance:
            node = bind.joints[k]
            warnings.warn(f"{doc.path}: skin {s} binds joint node {node} {gap[k]:.4g} away from skin {first[node]}; "
                          f"using skin {first[node]}", stacklevel=4)
    return nodes, positions


def _joint_names(doc: GltfDocument, nodes: list[int]) -> list[str]:
    """Node names, made unique (a missing name becomes joint_NODE, a repeated one NAME_NODE)."""
    raw = []
    for n in nodes:
        name = doc.gltf.nodes[n].name
        raw.append(name if isinstance(name, str) and name.strip() else f"joint_{n}")
    return [f"{name}_{n}" if raw.count(name) > 1 else name for name, n in zip(raw, nodes)]


def _vrm_bones(doc: GltfDocument, joint_of_node: dict[int, int]) -> tuple[dict[int, str], int | None]:
    """(joint index -> VRM bone name, VRM version 0/1, or None without a VRM extension)."""
    ext = doc.gltf.extensions or {}
    if not isinstance(ext, dict):
        raise doc.fail("extensions must be an object")
    if "VRMC_vrm" in ext:
        version, bones = 1, ext["VRMC_vrm"]["humanoid"]["humanBones"]
        pairs = [(bone, entry["node"]) for bone, entry in bones.items()]
    elif "VRM" in ext:
        version, bones = 0, ext["VRM"]["humanoid"]["humanBones"]
        pairs = [(entry["bone"], entry["node"]) for entry in bones]
    else:
        return {}, None
    out = {}
    for bone, node in pairs:
        if not isinstance(bone, str) or not isinstance(node, int):
            raise doc.fail(f"VRM humanoid bone {bone!r} has an invalid node {node!r}")
        if node in joint_of_node:
            out[joint_of_node[node]] = bone
    return out, version


# ----------------------------------------------------------------------------- meshes
def _triangles(doc: GltfDocument, primitive, mode: int, n_vertices: int, what: str) -> np.ndarray:
    """(F, 3) int64 faces of a triangle primitive (indices or implicit order; strips and fans unrolled)."""
    if primitive.indices is None:
        idx = np.arange(n_vertices, dtype=np.int64)
    else:
        idx = doc.accessor(primitive.indices, f"{what} indices")
        if idx.shape[1] != 1 or idx.dtype.kind != "i":
            raise doc.fail(f"{what} indices must be integer scalars")
        idx = idx[:, 0]
        if len(idx) and (idx.min() < 0 or idx.max() >= n_vertices):
            raise doc.fail(f"{what} indices reach vertex {idx.max()} of {n_vertices}")
    if mode == 4:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    k = np.arange(max(len(idx) - 2, 0))
    if mode == 5:  # strip: every other triangle swaps two corners to keep the winding
        odd = k % 2 == 1
        return np.stack([idx[k], np.where(odd, idx[k + 2], idx[k + 1]), np.where(odd, idx[k + 1], idx[k + 2])], axis=1)
    return np.stack([np.full(len(k), idx[0] if len(idx) else 0), idx[k + 1], idx[k + 2]], axis=1)  # fan


def _attributes(primitive) -> dict:
    attrs = primitive.attributes
    attrs = attrs if isinstance(attrs, dict) else vars(attrs)
    return {k: v for k, v in attrs.items() if v is not None}


def _without_nan(doc: GltfDocument, weights: np.ndarray, what: str) -> np.ndarray:
    """(n, 4) weights with NaN read as no weight (some exporters write NaN rows for unweighted
    vertices; those vertices then go to their nearest joint), with a warning."""
    nan = np.isnan(weights)
    if not nan.any():
        return weights
    warnings.warn(f"{doc.path}: {what}: {int(nan.any(axis=1).sum())} vertices have NaN weights; read as zero",
                  stacklevel=5)
    return np.where(nan, 0.0, weights)


def _vertex_weights(doc: GltfDocument, attrs: dict, n: int, n_joints: int, what: str):
    """(point, joint, weight) entries of all JOINTS_n/WEIGHTS_n sets, joints indexing the skin's
    joint list; None when the primitive has no JOINTS_0."""
    rows, cols, vals = [], [], []
    k = 0
    while f"JOINTS_{k}" in attrs:
        if f"WEIGHTS_{k}" not in attrs:
            raise doc.fail(f"{what} has JOINTS_{k} without WEIGHTS_{k}")
        joints = doc.accessor(attrs[f"JOINTS_{k}"], f"{what} JOINTS_{k}")
        weights = doc.accessor(attrs[f"WEIGHTS_{k}"], f"{what} WEIGHTS_{k}")
        if joints.dtype.kind != "i" or weights.dtype.kind != "f":
            raise doc.fail(f"{what}: JOINTS_{k} must be unsigned integers and WEIGHTS_{k} floats or normalised")
        if joints.shape != (n, 4) or weights.shape != (n, 4):
            raise doc.fail(f"{what}: JOINTS_{k}/WEIGHTS_{k} must be VEC4 with one entry per vertex")
        weights = _without_nan(doc, weights, f"{what} WEIGHTS_{k}")
        if not np.all(np.isfinite(weights)) or weights.min(initial=0) < 0:
            raise doc.fail(f"{what}: WEIGHTS_{k} holds negative or infinite weights")
        used = weights > 0
        if np.any(joints[used] >= n_joints):
            raise doc.fail(f"{what}: JOINTS_{k} refers to joint {joints[used].max()} of a {n_joints}-joint skin")
        rows.append(np.nonzero(used)[0]), cols.append(joints[used]), vals.append(weights[used])
        k += 1
    if k == 0:
        return None
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _skinned_vertices(doc: GltfDocument, raw: np.ndarray, entries, bind: _SkinBind, what: str):
    """File-coordinate vertices (n, 3) of a skinned primitive and its weight entries, vertices
    without weight bound to their nearest joint of the skin."""
    point, joint, weight = entries
    n = len(raw)
    total = np.bincount(point, weights=weight, minlength=n)
    if bind.per_joint:  # no IBMs: blend the joints' world matrices
        blend = np.zeros((n, 4, 4))
        np.add.at(blend, point, weight[:, None, None] * bind.vertex_matrix[joint])
        blend[total > 0] /= total[total > 0, None, None]
        blend[total <= 0] = bind.vertex_matrix[bind.reference]
        verts = np.einsum("nij,nj->ni", blend[:, :3, :3], raw) + blend[:, :3, 3]
    else:
        m = bind.vertex_matrix[bind.reference]
        verts = raw @ m[:3, :3].T + m[:3, 3]
    lonely = np.flatnonzero(total <= 0)
    if len(lonely):
        warnings.warn(f"{doc.path}: {what}: {len(lonely)} vertices have no skin weight; bound to their nearest joint",
                      stacklevel=5)
        _, nearest = cKDTree(bind.positions).query(verts[lonely])
        point = np.concatenate([point, lonely])
        joint = np.concatenate([joint, np.asarray(nearest, dtype=np.int64)])
        weight = np.concatenate([weight, np.ones(len(lonely))])
    return verts, (point, joint, weight)


@dataclass
class _Meshes:
    """Vertices (file coordinates), faces and weight entries (global vertex and final joint
    indices) gathered primitive by primitive."""

    vertices: list
    faces: list
    entries: list
    parts: list
    count: int = 0
    face_count: int = 0


@dataclass(frozen=True)
class _Rig:
    """What the meshes need from the skeleton: world matrices, node parents, skin binds,
    node -> final joint index, and the skeleton's root."""

    world: np.ndarray
    parent: np.ndarray
    binds: list[_SkinBind]
    joint_of_node: dict[int, int]
    root: int


def _add_block(doc: GltfDocument, out: _Meshes, attrs: dict, n: int, node, rig: _Rig, what: str) -> int:
    """Append one primitive's vertices and weights; returns its vertex count."""
    raw = doc.accessor(attrs["POSITION"], f"{what} POSITION")
    if raw.shape[1] != 3 or not np.all(np.isfinite(raw)):
        raise doc.fail(f"{what} POSITION must be finite VEC3")
    count = len(raw)
    bind = None if node.skin is None else doc.item(rig.binds, node.skin, f"node {n} skin")
    entries = None if bind is None else _vertex_weights(doc, attrs, count, len(bind.joints), what)
    if entries is None:  # rigid: the node's transform, bound to its nearest ancestor joint
        m = rig.world[n]
        verts = raw @ m[:3, :3].T + m[:3, 3]
        j = rig.parent[n]
        while j >= 0 and int(j) not in rig.joint_of_node:
            j = rig.parent[j]
        target = rig.joint_of_node[int(j)] if j >= 0 else rig.root
        point, joint, weight = np.arange(count), np.full(count, target), np.ones(count)
    else:
        verts, (point, local, weight) = _skinned_vertices(doc, raw, entries, bind, what)
        joint = np.array([rig.joint_of_node[j] for j in bind.joints], dtype=np.int64)[local]
    out.vertices.append(verts)
    out.entries.append((point + out.count, joint, weight))
    out.count += count
    return count


def _collect_meshes(doc: GltfDocument, in_scene: np.ndarray, rig: _Rig) -> _Meshes:
    out = _Meshes([], [], [], [])
    for n, node in enumerate(doc.gltf.nodes):
        if node.mesh is None or not in_scene[n]:
            continue
        mesh = doc.item(doc.gltf.meshes, node.mesh, f"node {n} mesh")
        blocks: dict[tuple, tuple[int, int]] = {}  # shared vertex attributes -> (start, count)
        for p, primitive in enumerate(mesh.primitives or []):
            what = f"mesh {node.mesh} primitive {p}"
            mode = 4 if primitive.mode is None else primitive.mode
            if mode not in _TRIANGLE_MODES + _OTHER_MODES:
                raise doc.fail(f"{what} has unknown mode {mode!r}")
            attrs = _attributes(primitive)
            if "POSITION" not in attrs:
                raise doc.fail(f"{what} has no POSITION")
            key = tuple(sorted((k, v) for k, v in attrs.items()
                               if k == "POSITION" or k.startswith(("JOINTS_", "WEIGHTS_"))))
            if key not in blocks:
                blocks[key] = (out.count, _add_block(doc, out, attrs, n, node, rig, what))
            start, count = blocks[key]
            faces = (_triangles(doc, primitive, mode, count, what) if mode in _TRIANGLE_MODES
                     else np.zeros((0, 3), dtype=np.int64))
            if node.skin is None and np.linalg.det(rig.world[n][:3, :3]) < 0:
                faces = faces[:, ::-1]  # a mirroring node: keep the winding outward
            out.faces.append(faces + start)
            out.parts.append(MeshPart(int(node.mesh), p, start, count, out.face_count, len(faces)))
            out.face_count += len(faces)
    return out


# ----------------------------------------------------------------------------- the loader
def _load(doc: GltfDocument) -> RiggedMesh:
    if not doc.gltf.skins:
        raise doc.fail("the file has no skins (not a rigged character)")
    parent, world = _hierarchy(doc)
    depth = _depth(parent)
    binds = [_skin_bind(doc, i, skin, world, depth) for i, skin in enumerate(doc.gltf.skins)]
    joint_nodes, positions = _merge_skins(doc, binds)
    merged = {node: i for i, node in enumerate(joint_nodes)}
    joint_parent = np.full(len(joint_nodes), -1, dtype=np.int64)
    for i, node in enumerate(joint_nodes):
        j = parent[node]
        while j >= 0 and int(j) not in merged:
            j = parent[j]
        joint_parent[i] = merged[int(j)] if j >= 0 else -1
    names = _joint_names(doc, joint_nodes)
    vrm_bones, vrm_version = _vrm_bones(doc, merged)
    names, naming = body_names(names, joint_parent, positions, vrm_bones, vrm_version or 0)
    skeleton = Skeleton.from_parent_names(
        names, [names[p] if p >= 0 else None for p in joint_parent], positions)
    final = {node: skeleton.index(names[i]) for node, i in merged.items()}
    rig = _Rig(world, parent, binds, final, 0)
    meshes = _collect_meshes(doc, _scene_nodes(doc, parent), rig)
    if meshes.count == 0:
        raise doc.fail("no mesh in the scene uses the skins")
    vertices = np.concatenate(meshes.vertices).astype(np.float32)
    if not np.all(np.isfinite(vertices)):
        raise doc.fail("vertex coordinates overflow float32")
    point, joint, weight = (np.concatenate(part) for part in zip(*meshes.entries))
    index, weights = top4_rows(point, joint, weight, len(vertices), len(skeleton))
    matrix, rule = facing_matrix(skeleton.names, skeleton.positions, vrm_version)
    springs = vrm_springs(doc.gltf.extensions, {node: skeleton.names[i] for node, i in final.items()}, str(doc.path))
    return RiggedMesh(
        path=str(doc.path), vertices=vertices, faces=np.concatenate(meshes.faces).astype(np.int64),
        skeleton=skeleton, skin=SkinWeights(vertices, index, weights), facing_matrix=matrix, facing_rule=rule,
        naming=naming, parts=tuple(meshes.parts), springs=springs)


def load_rigged(path: str | os.PathLike) -> RiggedMesh:
    """Read a skinned .glb/.gltf/.vrm file, or an .fbx through assimp (drive_core.io.fbx); see the
    module docstring for the coordinates.

    Raises DriveFormatError naming the file for anything malformed (compressed data that does not
    decode included), for files without skins, and for required extensions it cannot read."""
    return rigged_from_document(read_document(path))


def rigged_from_document(doc: GltfDocument) -> RiggedMesh:
    """`load_rigged` for a document already read (see read_gltf); the same errors."""
    try:
        return _load(doc)
    except DriveFormatError:
        raise
    except DriveValueError as exc:  # skeleton/skin invariants broken by the file's data
        raise doc.fail(str(exc)) from None
    except MALFORMED as exc:
        raise doc.fail(f"malformed glTF data: {type(exc).__name__}: {exc}") from None

"""Undoable edits of a rig in the file's frame (the frame of `AppState.rig`).

`RigEditor` moves joints (one at a time, optionally mirrored across the character's sagittal
plane, or dragged: a whole drag is one undo step), renames, regroups, reparents, adds, inserts
and deletes joints, snaps a joint to the centre of the body's cross-section, and keeps per-chain
spring settings. As in Blender's edit mode, moving a joint moves only that joint.

Every edit builds a new immutable `_State` (the rig, with its spring settings, and skin_stale);
the undo and redo stacks hold whole states, which share the arrays an edit did not change, so a step costs a
skeleton unless it re-indexes the skin (reparent, insert, delete). A failed edit raises
DriveValueError and changes nothing.

Edits that change positions, structure or groups leave the skin weights of the previous state
(re-indexed to the new joint order) and mark them stale; `set_skin` installs recomputed weights
(not an undo step: undo returns to the skin that went with the earlier state).

`replace_skeleton` puts in a whole new skeleton (re-decoded at another density, or re-sampled
around the kept joints) as one step, with its own skin or the old one carried over by name.

Spring settings are the rig's own (`Rig.springs`, written to rig files): SpringParams keyed by
the name of a chain's first joint (`find_chains`), the key `SpringRig` and `simulate` read, with
gravity_dir in the file's frame. They follow renames and structural edits to the chain that now
holds their joint; entries on joints that start no chain (as imported) are kept as they are.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from drive_core.animation.springs import find_chains
from drive_core.spring_params import SpringParams, default_params
from drive_core.errors import DriveValueError
from drive_core.rig import Rig, SkinWeights
from drive_core.skeleton import GROUPS, Skeleton

#: Undo steps kept; older ones are forgotten.
HISTORY_LIMIT = 200
#: snap_to_section: half-thickness of the slab across the bone, and the radius searched around
#: the joint, as fractions of the character's height (the points' largest robust extent).
SLAB_HALF_THICKNESS = 0.02
SECTION_RADIUS = 0.15
#: snap_to_section: points in grid cells this fraction of the height apart, or nearer (26-neighbour
#: cells), belong to one blob.
BLOB_CELL = 0.01
#: A new joint with no bone to follow is put this far along the file's +Y, metres.
DEFAULT_OFFSET_M = 0.05
#: Joint names that give the character's left-right axis (with their counterpart), lower case.
_SIDE_WORDS = ("upperleg", "upleg", "thigh", "shoulder", "clavicle")

_SWAP = {"L": "R", "R": "L", "l": "r", "r": "l", "Left": "Right", "Right": "Left", "left": "right",
         "right": "left", "LEFT": "RIGHT", "RIGHT": "LEFT"}
#: Side markers, tried in order: J_Bip_L_Hand / Arm_L_01, hand.L / hand_L, L_hand / L.hand, LeftHand.
_SIDE_PATTERNS = (re.compile(r"(?<=_)[LRlr](?=_)"), re.compile(r"(?<=[._])[LRlr]$"), re.compile(r"^[LRlr](?=[._])"),
                  re.compile(r"Left|Right|left|right|LEFT|RIGHT"))


def side_swaps(name: str) -> list[tuple[str, str]]:
    """(side "L"/"R" the name is on, the name with its sides swapped), one per side marker found,
    in the order of _SIDE_PATTERNS."""
    out = []
    for pattern in _SIDE_PATTERNS:
        found = pattern.search(name)
        if found:
            out.append((found.group(0)[0].upper(), pattern.sub(lambda m: _SWAP[m.group(0)], name)))
    return out


def default_mirror_plane(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,), unit normal (3,)) of the character's sagittal plane: through the hips joint
    (J_Bip_C_Hips, else the first root), the normal summing right -> left over the upper-leg and
    shoulder pairs found by name, or +X when there are none."""
    names = skeleton.names
    if not names:
        return np.zeros(3), np.array([1.0, 0.0, 0.0])
    hips = names.index("J_Bip_C_Hips") if "J_Bip_C_Hips" in names else int(np.flatnonzero(skeleton.parents < 0)[0])
    pos = skeleton.positions.astype(np.float64)
    normal = np.zeros(3)
    for j, name in enumerate(names):
        if not any(w in name.lower() for w in _SIDE_WORDS):
            continue
        for side, other in side_swaps(name):
            if side == "L" and other in names:
                normal += pos[j] - pos[names.index(other)]
                break
    norm = np.linalg.norm(normal)
    return pos[hips], normal / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])


def fresh_name(base: str, taken) -> str:
    """A name not in `taken` made from `base`: a trailing number counted up (J_Sec_Hair1_03 ->
    J_Sec_Hair1_04), else _1, _2... appended."""
    m = re.fullmatch(r"(.*?)(\d+)", base)
    stem, n, width = (m.group(1), int(m.group(2)), len(m.group(2))) if m else (base + "_", 0, 1)
    while True:
        n += 1
        name = f"{stem}{n:0{width}d}"
        if name not in taken:
            return name


@dataclass(frozen=True)
class _State:
    """One point of the history."""

    rig: Rig
    skin_stale: bool


@dataclass(frozen=True)
class _Drag:
    joint: int
    mirror: bool
    start: _State
    label: str = ""


class RigEditor:
    """Edits `rig` (file frame) with undo/redo.

    mirror_plane: (point (3,), normal (3,)) of the character's sagittal plane in the file frame
    (default `default_mirror_plane`). skin_stale: whether the rig's skin is already out of date
    (always so without a skin).
    """

    def __init__(self, rig: Rig, mirror_plane=None, skin_stale: bool = False):
        point, normal = default_mirror_plane(rig.skeleton) if mirror_plane is None else mirror_plane
        point, normal = np.asarray(point, dtype=np.float64), np.asarray(normal, dtype=np.float64)
        if point.shape != (3,) or normal.shape != (3,) or not np.isfinite([*point, *normal]).all() \
                or np.linalg.norm(normal) < 1e-9:
            raise DriveValueError("mirror_plane must be a point (3,) and a non-zero normal (3,)")
        self.mirror_point, self.mirror_normal = point, normal / np.linalg.norm(normal)
        self._state = _State(rig, skin_stale or rig.skin is None)
        self._undo: list[tuple[str, _State]] = []
        self._redo: list[tuple[str, _State]] = []
        self._drag: _Drag | None = None
        self._revision = 0
        self._skin_revision = 0

    # ------------------------------------------------------------------ reading
    @property
    def rig(self) -> Rig:
        return self._state.rig

    @property
    def skeleton(self) -> Skeleton:
        return self._state.rig.skeleton

    @property
    def revision(self) -> int:
        """Increases on every change: edits, drag updates, undo, redo, set_skin."""
        return self._revision

    @property
    def skin_revision(self) -> int:
        """Increases whenever the rig's skin object changes (set_skin, re-indexing edits, undo or
        redo across them), not when only joints move: re-upload skin weights on this one."""
        return self._skin_revision

    @property
    def skin_stale(self) -> bool:
        return self._state.skin_stale

    @property
    def dragging(self) -> bool:
        return self._drag is not None

    def can_undo(self) -> bool:
        return bool(self._undo) or self._drag is not None

    def can_redo(self) -> bool:
        return bool(self._redo) and self._drag is None

    def undo_label(self) -> str | None:
        if self._drag is not None:
            return self._drag.label or None
        return self._undo[-1][0] if self._undo else None

    def redo_label(self) -> str | None:
        return self._redo[-1][0] if self._redo and self._drag is None else None

    def mirror_of(self, joint: int) -> int | None:
        """The joint's left/right counterpart by name, or None (centre joints, unpaired names)."""
        names = self.skeleton.names
        for _, other in side_swaps(names[self._joint(joint)]):
            if other in names:
                return names.index(other)
        return None

    def reflect(self, position) -> np.ndarray:
        """(3,) float64: `position` (3,) mirrored across the sagittal plane."""
        p = np.asarray(position, dtype=np.float64)
        return p - 2.0 * np.dot(p - self.mirror_point, self.mirror_normal) * self.mirror_normal

    def chain_root_of(self, joint: int) -> int | None:
        """The first joint of the spring chain holding `joint`, or None for a body joint."""
        name = _chain_roots(self.skeleton).get(self.skeleton.names[self._joint(joint)])
        return None if name is None else self.skeleton.index(name)

    def spring_params(self, chain_root: int) -> SpringParams:
        """The spring settings of the chain holding `chain_root` (any of its joints): the override,
        else `default_params` of the chain's group."""
        root = self._chain(chain_root)
        params = self.rig.springs.get(self.skeleton.names[root])
        return params if params is not None else default_params(self.skeleton.groups[root])

    @property
    def spring_overrides(self) -> dict[str, SpringParams]:
        """Chain root name -> SpringParams (gravity_dir in the file's frame): `rig.springs`, the
        `params` mapping of SpringRig / simulate."""
        return dict(self.rig.springs)

    # ------------------------------------------------------------------ history
    def undo(self) -> str | None:
        """Undo the last step (a drag in progress ends first and is that step); returns its label."""
        if self._drag is not None:
            self.end_drag()
        if not self._undo:
            return None
        label, state = self._undo.pop()
        self._redo.append((label, self._state))
        self._set(state)
        return label

    def redo(self) -> str | None:
        if not self._redo or self._drag is not None:
            return None
        label, state = self._redo.pop()
        self._undo.append((label, self._state))
        self._set(state)
        return label

    def set_skin(self, skin: SkinWeights) -> None:
        """Install weights recomputed for the current skeleton (not an undo step); clears skin_stale."""
        self._no_drag()
        if not isinstance(skin, SkinWeights):
            raise DriveValueError("set_skin needs SkinWeights")
        old = self.rig.skin
        if old is not None and len(skin) != len(old):
            raise DriveValueError(f"the new skin covers {len(skin):,} points, the rig's {len(old):,}")
        self._set(_State(replace(self.rig, skin=skin), False))

    # ------------------------------------------------------------------ moving
    def move(self, joint: int, position, mirror: bool = False) -> None:
        """Put `joint` at `position` (3,); with mirror, its counterpart at the reflection too."""
        self._no_drag()
        label, state = self._moved(self._state, joint, position, mirror)
        self._commit(label, state)

    def begin_drag(self, joint: int, mirror: bool = False) -> None:
        self._no_drag()
        self._drag = _Drag(self._joint(joint), bool(mirror), self._state)

    def drag_to(self, position) -> None:
        """Move the dragged joint (from where the drag began) to `position` (3,)."""
        if self._drag is None:
            raise DriveValueError("no joint is being dragged")
        label, state = self._moved(self._drag.start, self._drag.joint, position, self._drag.mirror)
        self._drag = replace(self._drag, label=label)
        if state is not self._state:
            self._set(state)

    def end_drag(self) -> str | None:
        """Finish the drag as one undo step (none when nothing moved); returns its label."""
        drag, self._drag = self._drag, None
        if drag is None or self._state is drag.start:
            return None
        self._push(drag.label, drag.start)
        return drag.label

    def cancel_drag(self) -> None:
        """Put the dragged joints back where the drag began."""
        drag, self._drag = self._drag, None
        if drag is not None and self._state is not drag.start:
            self._set(drag.start)

    def snap_to_section(self, joint: int, points) -> None:
        """Move `joint` to the centroid of the body's cross-section around it: of `points` (N, 3)
        (file-frame splat means) within SLAB_HALF_THICKNESS of the plane through the joint across
        its bone (to the parent; to the first child for a root) and SECTION_RADIUS of the joint,
        the connected blob nearest the joint, its centroid projected onto that plane."""
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or not len(pts):
            raise DriveValueError(f"snap_to_section needs points (N, 3), got {pts.shape}")
        axis = _bone_axis(sk, j)
        lo, hi = np.percentile(pts, [0.5, 99.5], axis=0)
        height = float(np.max(hi - lo))
        head = sk.positions[j].astype(np.float64)
        rel = pts - head
        near = (np.abs(rel @ axis) <= SLAB_HALF_THICKNESS * height) & \
               (np.linalg.norm(rel, axis=1) <= SECTION_RADIUS * height)
        if height <= 0 or not near.any():
            raise DriveValueError(f"no splats lie across the bone of {sk.names[j]} within "
                                  f"{SECTION_RADIUS * height:.3f} m of it")
        blob = _nearest_blob(rel[near], BLOB_CELL * height)
        centre = blob.mean(axis=0)
        centre -= np.dot(centre, axis) * axis
        _, state = self._moved(self._state, j, head + centre, False)
        self._commit(f"Snap {sk.names[j]} to its section", state)

    # ------------------------------------------------------------------ naming and groups
    def rename(self, joint: int, name: str) -> None:
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        name = str(name).strip()
        if not name:
            raise DriveValueError("a joint name cannot be empty")
        if name == sk.names[j]:
            return
        if name in sk.names:
            raise DriveValueError(f"another joint is already named {name!r}")
        old = sk.names[j]
        names = sk.names[:j] + (name,) + sk.names[j + 1:]
        skeleton = Skeleton(names, sk.parents, sk.positions, sk.groups)
        rig = Rig(skeleton, self.rig.skin, self.rig.source, _rekey(self.rig.springs, sk, skeleton, {old: name}))
        self._commit(f"Rename {old} to {name}", replace(self._state, rig=rig))

    def set_group(self, joint: int, group: str) -> None:
        """Change a joint's group (GROUPS); the skinning depends on groups, so the skin goes stale."""
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        if group not in GROUPS:
            raise DriveValueError(f"unknown group {group!r}: use {', '.join(GROUPS)}")
        if group == sk.groups[j]:
            return
        if group != "body" and sk.parents[j] < 0:
            raise DriveValueError(f"{sk.names[j]} is a root: a {group} joint must hang from a parent")
        groups = sk.groups[:j] + (group,) + sk.groups[j + 1:]
        skeleton = Skeleton(sk.names, sk.parents, sk.positions, groups)
        self._commit(f"Set {sk.names[j]} to {group}", self._restated(skeleton, self.rig.skin))

    def set_spring_params(self, chain_root: int, params: SpringParams) -> None:
        """Override the spring settings of the chain holding `chain_root` (any of its joints)."""
        self._no_drag()
        root = self._chain(chain_root)
        if not isinstance(params, SpringParams):
            raise DriveValueError("set_spring_params needs SpringParams")
        if params == self.spring_params(root):
            return
        name = self.skeleton.names[root]
        rig = replace(self.rig, springs={**self.rig.springs, name: params})
        self._commit(f"Spring settings of {name}", replace(self._state, rig=rig))

    # ------------------------------------------------------------------ structure
    def reparent(self, joint: int, new_parent: int) -> None:
        """Hang `joint` (with its subtree) from `new_parent`; joints are re-sorted parents first
        and the skin's indices follow them."""
        self._no_drag()
        j, p = self._joint(joint), self._joint(new_parent)
        sk = self.skeleton
        if p == j or j in _ancestors(sk, p):
            raise DriveValueError(f"cannot hang {sk.names[j]} from {sk.names[p]}: it would become its own descendant")
        if sk.parents[j] == p:
            return
        parents = [sk.names[q] if q >= 0 else None for q in sk.parents]
        parents[j] = sk.names[p]
        self._commit(f"Reparent {sk.names[j]} to {sk.names[p]}",
                     self._rebuilt(list(sk.names), parents, sk.positions, list(sk.groups), list(sk.names)))

    def add_child(self, joint: int) -> int:
        """A new joint under `joint`, half a bone length further along its bone (the first child's
        direction for a root), named from it, in its group. Returns the new joint's index."""
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        pos = sk.positions.astype(np.float64)
        p, kids = int(sk.parents[j]), sk.children(j)
        if p >= 0 and np.linalg.norm(pos[j] - pos[p]) > 1e-6:
            offset = 0.5 * (pos[j] - pos[p])
        elif kids and np.linalg.norm(pos[kids[0]] - pos[j]) > 1e-6:
            offset = 0.5 * (pos[kids[0]] - pos[j])
        else:
            offset = np.array([0.0, DEFAULT_OFFSET_M, 0.0])
        name = fresh_name(sk.names[j], sk.names)
        skeleton = Skeleton(sk.names + (name,), np.append(sk.parents, j), np.vstack([pos, pos[j] + offset]),
                            sk.groups + (sk.groups[j],))
        self._commit(f"Add {name}", self._restated(skeleton, self.rig.skin))
        return len(sk)

    def insert_in_bone(self, joint: int) -> int:
        """A new joint halfway between `joint` and its parent, becoming `joint`'s parent (named from
        the parent, in `joint`'s group). Returns the new joint's index."""
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        p = int(sk.parents[j])
        if p < 0:
            raise DriveValueError(f"{sk.names[j]} is a root: it has no bone to insert a joint into")
        name = fresh_name(sk.names[p], sk.names)
        parents = [sk.names[q] if q >= 0 else None for q in sk.parents] + [sk.names[p]]
        parents[j] = name
        mid = 0.5 * (sk.positions[j].astype(np.float64) + sk.positions[p])
        state = self._rebuilt(list(sk.names) + [name], parents, np.vstack([sk.positions, mid]),
                              list(sk.groups) + [sk.groups[j]], list(sk.names))
        self._commit(f"Insert {name}", state)
        return state.rig.skeleton.index(name)

    def delete(self, joint: int) -> None:
        """Remove `joint`: its children hang from its parent, which also takes its skin weights."""
        self._no_drag()
        j = self._joint(joint)
        sk = self.skeleton
        p = int(sk.parents[j])
        if p < 0:
            raise DriveValueError(f"{sk.names[j]} is a root and cannot be deleted")
        keep = [k for k in range(len(sk)) if k != j]
        parent_name = [sk.names[q] if q >= 0 else None for q in sk.parents]
        parents = [sk.names[p] if parent_name[k] == sk.names[j] else parent_name[k] for k in keep]
        weights_to = [sk.names[p] if k == j else sk.names[k] for k in range(len(sk))]
        kids = sk.children(j)
        carry = {sk.names[j]: sk.names[kids[0]]} if kids else {}
        state = self._rebuilt([sk.names[k] for k in keep], parents, sk.positions[keep], [sk.groups[k] for k in keep],
                              weights_to, carry)
        self._commit(f"Delete {sk.names[j]}", state)

    def replace_skeleton(self, skeleton: Skeleton, label: str, skin: SkinWeights | None = None,
                         merge: bool = False) -> None:
        """Make `skeleton` (file frame) the rig's as one undo step `label` (none when nothing
        changes): with `skin` (weights computed for it), else the current weights carried over by
        joint name (a joint that is gone gives its weights to its nearest ancestor still there)
        and marked stale. Spring settings follow their chains. merge: fold into the last step when
        it has this label and nothing was undone since (a slider dragged: one step)."""
        self._no_drag()
        old = self.skeleton
        if skin is None and old.names == skeleton.names and old.groups == skeleton.groups \
                and np.array_equal(old.parents, skeleton.parents) and np.array_equal(old.positions, skeleton.positions):
            return
        stale = skin is None
        if stale and self.rig.skin is not None:
            new_index = {n: i for i, n in enumerate(skeleton.names)}
            remap = np.zeros(len(old), dtype=np.int32)
            for j in range(len(old)):
                k = j
                while k >= 0 and old.names[k] not in new_index:
                    k = int(old.parents[k])
                remap[j] = new_index[old.names[k]] if k >= 0 else 0
            skin = _merged(self.rig.skin.points, remap[self.rig.skin.joint_index], self.rig.skin.joint_weight)
        state = _State(Rig(skeleton, skin, self.rig.source, _rekey(self.rig.springs, old, skeleton, {})), stale)
        if merge and self._undo and self._undo[-1][0] == label and not self._redo:
            self._set(state)
        else:
            self._commit(label, state)

    # ------------------------------------------------------------------ internals
    def _joint(self, joint) -> int:
        n = len(self.skeleton)
        if isinstance(joint, (bool, np.bool_)) or not isinstance(joint, (int, np.integer)) or not 0 <= joint < n:
            raise DriveValueError(f"no joint {joint!r}: the rig has joints 0..{n - 1}")
        return int(joint)

    def _chain(self, joint) -> int:
        root = self.chain_root_of(joint)
        if root is None:
            raise DriveValueError(f"{self.skeleton.names[int(joint)]} is a body joint: it has no spring chain")
        return root

    def _no_drag(self) -> None:
        if self._drag is not None:
            raise DriveValueError("finish dragging the joint first")

    def _moved(self, state: _State, joint: int, position, mirror: bool) -> tuple[str, _State]:
        """(label, `state` with `joint` at `position` and, with mirror, its counterpart at the
        reflection); `state` itself when nothing moves."""
        j = self._joint(joint)
        p = np.asarray(position, dtype=np.float64)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise DriveValueError(f"a joint position must be three finite numbers, got {position!r}")
        sk = state.rig.skeleton
        pos = sk.positions.copy()
        pos[j] = p
        other = self.mirror_of(j) if mirror else None
        if other is not None:
            pos[other] = self.reflect(p)
        label = f"Move {sk.names[j]}" + (f" and {sk.names[other]}" if other is not None else "")
        if np.array_equal(pos, sk.positions):
            return label, state
        return label, _State(replace(state.rig, skeleton=Skeleton(sk.names, sk.parents, pos, sk.groups)), True)

    def _restated(self, skeleton: Skeleton, skin: SkinWeights | None, carry: Mapping[str, str] | None = None) -> _State:
        """The current state with a new skeleton and skin (stale), spring settings re-keyed."""
        springs = _rekey(self.rig.springs, self.skeleton, skeleton, carry or {})
        return _State(Rig(skeleton, skin, self.rig.source, springs), True)

    def _rebuilt(self, names: list[str], parent_names: list[str | None], positions, groups: list[str],
                 weights_to: list[str], carry: Mapping[str, str] | None = None) -> _State:
        """A state with the joints re-sorted parents first (Skeleton.from_parent_names); the skin's
        weights of old joint i go to the joint named weights_to[i] (merged with any already in
        the row); spring overrides follow `carry` (old name -> name) and the new chains."""
        skeleton = Skeleton.from_parent_names(names, parent_names, positions, groups)
        skin = self.rig.skin
        if skin is not None:
            new_index = {n: i for i, n in enumerate(skeleton.names)}
            remap = np.array([new_index[n] for n in weights_to], dtype=np.int32)
            skin = _merged(skin.points, remap[skin.joint_index], skin.joint_weight)
        return self._restated(skeleton, skin, carry)

    def _commit(self, label: str, state: _State) -> None:
        if state is not self._state:
            self._push(label, self._state)
            self._set(state)

    def _push(self, label: str, before: _State) -> None:
        self._undo.append((label, before))
        del self._undo[:-HISTORY_LIMIT]
        self._redo.clear()

    def _set(self, state: _State) -> None:
        if state.rig.skin is not self._state.rig.skin:
            self._skin_revision += 1
        self._state = state
        self._revision += 1


def _chain_roots(skeleton: Skeleton) -> dict[str, str]:
    """Joint name -> the name of the first joint of its spring chain, for every non-body joint."""
    out = {}
    for chain in find_chains(skeleton):
        for j in chain.joints:
            out[skeleton.names[j]] = skeleton.names[chain.joints[0]]
    return out


def _rekey(springs: Mapping[str, SpringParams], old: Skeleton, new: Skeleton, carry: Mapping[str, str]) -> dict:
    """Spring settings for `new`, made from `old`'s: an entry on a chain root goes to the root of
    the chain that now holds its joint (renamed or replaced by `carry`: old name -> new name),
    or is dropped when that joint is gone or in the body; other entries (inert) stay on their
    joint while it exists. Of two landing on one key, the chain root's (then the first) is kept."""
    old_roots = set(_chain_roots(old).values())
    new_roots = _chain_roots(new)
    out: dict[str, SpringParams] = {}
    for name, params in springs.items():
        if name in old_roots and new_roots.get(carry.get(name, name)) is not None:
            out.setdefault(new_roots[carry.get(name, name)], params)
    for name, params in springs.items():
        if name not in old_roots and carry.get(name, name) in new.names:
            out.setdefault(carry.get(name, name), params)
    return out


def _ancestors(skeleton: Skeleton, joint: int) -> set[int]:
    out = set()
    while joint >= 0:
        out.add(joint)
        joint = int(skeleton.parents[joint])
    return out


def _merged(points: np.ndarray, index: np.ndarray, weight: np.ndarray) -> SkinWeights:
    """SkinWeights from rows whose index (N, 4) may repeat a joint: the repeats' weights (N, 4)
    are added into the first slot of that joint, and the rows renormalised."""
    index, weight = index.copy(), weight.astype(np.float64)
    for a in range(4):
        for b in range(a + 1, 4):
            same = index[:, a] == index[:, b]
            weight[same, a] += weight[same, b]
            weight[same, b] = 0.0
    weight /= weight.sum(axis=1, keepdims=True)
    return SkinWeights(points, index, weight)


def _bone_axis(skeleton: Skeleton, joint: int) -> np.ndarray:
    """(3,) unit direction of the bone to the joint's parent, else to its first child."""
    pos = skeleton.positions.astype(np.float64)
    p = int(skeleton.parents[joint])
    candidates = ([pos[joint] - pos[p]] if p >= 0 else []) + [pos[c] - pos[joint] for c in skeleton.children(joint)]
    for d in candidates:
        n = np.linalg.norm(d)
        if n > 1e-6:
            return d / n
    raise DriveValueError(f"{skeleton.names[joint]} has no bone to take a cross-section across")


def _nearest_blob(rel: np.ndarray, cell: float) -> np.ndarray:
    """The points of rel (M, 3) (relative to the joint) connected to the one nearest the joint:
    points fall into grid cells of size `cell`, and touching cells (26 neighbours) connect."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    cells, which = np.unique(np.floor(rel / cell).astype(np.int64), axis=0, return_inverse=True)
    which = which.reshape(-1)
    pairs = cKDTree(cells).query_pairs(r=1.75, output_type="ndarray")  # sqrt(3) < 1.75 < 2
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(cells), len(cells)))
    _, label = connected_components(graph, directed=False)
    nearest = int(np.argmin(np.linalg.norm(rel, axis=1)))
    return rel[label[which] == label[which[nearest]]]

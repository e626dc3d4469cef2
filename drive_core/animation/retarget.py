"""Retargeting a Motion onto a rig: name matching, per-bone direction matching, root motion.

Names. `match_names` scores every table of `bvh_names.TABLES` by the VRoid core body joints it
finds in the source (ties: by its tips and signature names found, then table order) and also runs
`fuzzy_mapping`, which finds the body by words and structure rather than exact names; the fuzzy
result wins only when it finds more core joints. Either way the result says which convention was
chosen and which core joints are missing.

Rotations. A rig's rest orientations are the world frame (`pose.py`), so a target joint's local
rotation is `R_parent^T · R_joint` for world rotations R. Walking the target parents first:

* the hips get the rotation taking the rig's rest frame onto the source's, built from the
  left-right axis between the upper legs (kept exactly) and the axis from the hips up the spine;
* the joint both arms hang from (UpperChest in the VRoid body; the nearest turned joint above it
  where the source has no UpperChest, as in Bandai) likewise, from its bone towards the neck
  (kept exactly) and the left-right axis between the shoulders' heads (between the upper arms
  where the source's clavicles start at the centre, as in CMU);
* any other matched body joint with a *guide* (the next joint down its chain in `_GUIDES` that
  both skeletons have, not at the same place, e.g. UpperArm -> LowerArm, LowerArm -> Hand ->
  HandTip_End, Spine -> Chest or, without a Chest, -> UpperChest/Neck) gets its parent's world
  rotation, then a twist about its rest bone axis, then the shortest rotation taking the bone onto
  the source bone's world direction from the source's forward kinematics. So bone directions match
  the source whatever the two rest poses are (T-pose, A-pose, CMU's hanging arms, Bandai's bones
  along X). The twist is the source bone's roll relative to its parent bone (the swing-twist split
  of the source's relative rotation about the bone's zero-pose axis): it keeps head turns,
  forearm roll and elbows and knees bending in their hinge planes. It is kept only where the bone
  meets its parent bone at about the same angle in the source's zero pose and the rig's rest pose
  (within `TWIST_REST_TOLERANCE`, since otherwise "no roll" means different things in the two
  skeletons) and where the clip's median twist is at most `MAX_MEDIAN_TWIST` (a larger one is an
  offset of a zero pose that is no rest pose); elsewhere the bone rolls with its parent.
* every other joint (no match, no guide, hair, cloth, anything outside the hips' subtree) keeps
  its parent's rotation: local identity.

Tips. The head's and hands' guides (HeadTop_End, HandTip_End) come from a named source joint
(HeadTop_End, a middle or index finger, CMU's LFingers), else from the source joint's End Site
when it meets the incoming bone at about the same angle as the rig's tip does (an A-Frame VRM
head End Site points forward and is refused), else, where the rig's tip continues its incoming
bone, from a virtual tip continuing the source's incoming bone in the joint's own frame (several
Bandai files have zero End Sites). Toes have no guide and move with the feet.

Root motion. Source positions are scaled by `root_scale` = rig leg / source leg (hip joint to
ankle, summed over thigh and shin, mean of the sides). The rig's hips start at their rest x/z and
move by the scaled horizontal displacement of the source hips (`in_place=True`: they stay at rest
x/z); their height is the scaled source height plus one offset for the whole clip, chosen so the
lowest foot or toe joint (the Foot and ToeBase joints and their descendants) over the whole clip
is exactly as high as the lowest of them in the rest pose. No frame is below that level (with a
rig standing on y = 0: no foot below the ground) and the clip is shifted as a whole, so nothing
pops; a clip that never touches the ground (a jump cut mid-air) is lowered onto it.
"""

from __future__ import annotations

import re
import types
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from drive_core.animation.bvh_names import TABLES, NameTable, bare_name
from drive_core.motion import Motion, leg_length
from drive_core.pose import rest_offsets, skeleton_motion
from drive_core.errors import DriveValueError
from drive_core.rotation import matrix_to_quat, quat_to_matrix
from drive_core.skeleton import CORE_BODY_JOINTS, Skeleton

#: Twist is taken from the source only where the angle between a bone and its parent bone differs
#: by less than this (radians) between the source's zero pose and the rig's rest pose.
TWIST_REST_TOLERANCE = float(np.radians(30.0))
#: A bone whose source twist is larger than this (radians) in most frames keeps no twist: such a
#: roll comes from a zero pose that is no rest pose (Bandai's right thigh is rolled ~170 degrees).
MAX_MEDIAN_TWIST = float(np.radians(60.0))
#: Joints closer than this (metres) in the rest / zero pose count as one place (no bone).
MIN_BONE_M = 1e-4
#: The convention name `match_names` reports for the fuzzy matcher.
FUZZY = "fuzzy"

_HIPS, _HEAD, _HEAD_TOP = "J_Bip_C_Hips", "J_Bip_C_Head", "J_Bip_C_HeadTop_End"
_SPINE = ("J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest", "J_Bip_C_Neck", _HEAD)


def _sided(short: str) -> tuple[str, str]:
    return f"J_Bip_L_{short}", f"J_Bip_R_{short}"


def _along(chain: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """{joint: the next two joints} along a chain of body joints."""
    return {chain[k]: tuple(chain[k + 1:k + 3]) for k in range(len(chain) - 1)}


#: Body joint -> the joints down its chain that can guide its direction, nearest first.
_GUIDES: dict[str, tuple[str, ...]] = {
    "J_Bip_C_Spine": _SPINE[1:], "J_Bip_C_Chest": _SPINE[2:], "J_Bip_C_UpperChest": _SPINE[3:],
    "J_Bip_C_Neck": (_HEAD, _HEAD_TOP), _HEAD: (_HEAD_TOP,),
}
for _side in "LR":
    _GUIDES.update(_along([f"J_Bip_{_side}_{p}" for p in ("Shoulder", "UpperArm", "LowerArm", "Hand", "HandTip_End")]))
    _GUIDES.update(_along([f"J_Bip_{_side}_{p}" for p in ("UpperLeg", "LowerLeg", "Foot", "ToeBase")]))
#: Tips: body end -> the joint it is the tip of.
_TIPS = {_HEAD_TOP: _HEAD, "J_Bip_L_HandTip_End": "J_Bip_L_Hand", "J_Bip_R_HandTip_End": "J_Bip_R_Hand"}
_UPPER_LEGS, _UPPER_ARMS, _SHOULDERS = _sided("UpperLeg"), _sided("UpperArm"), _sided("Shoulder")


@dataclass(frozen=True)
class NameMatch:
    """convention: the table's name (`bvh_names.TABLES`) or "fuzzy". mapping: VRoid body joint ->
    source joint name, for the joints found (core joints and named tips). missing: the core VRoid
    joints (`CORE_BODY_JOINTS`) not found, in that order."""

    convention: str
    mapping: Mapping[str, str]
    missing: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class RetargetResult:
    """motion: a Motion over the target's joints (same names and order), local rotations relative
    to the target's rest pose. convention, mapping, missing: as in `NameMatch`. root_scale: target
    leg length / source leg length, the factor applied to the source's root motion."""

    motion: Motion
    convention: str
    mapping: Mapping[str, str]
    missing: tuple[str, ...]
    root_scale: float


# ----------------------------------------------------------------------------------------------
# Name matching


def match_names(source: Motion, convention: str | None = None) -> NameMatch:
    """Find the VRoid body joints in `source`'s joints. convention: None (detect: the best table,
    or the fuzzy matcher where it finds more core joints), a table name or "fuzzy"."""
    names = source.joint_names
    known = [t.name for t in TABLES] + [FUZZY]
    if convention is not None and convention not in known:
        raise DriveValueError(f"unknown naming convention {convention!r}: use one of {', '.join(known)}")
    found: dict[str, dict[str, int]] = {}
    if convention in (None, FUZZY):
        found[FUZZY] = fuzzy_mapping(names, source.parents, _zero_pose(source))
    scores = {}
    for order, table in enumerate(TABLES):
        if convention not in (None, table.name):
            continue
        found[table.name] = mapping = _table_mapping(names, table)
        bare = {bare_name(n) for n in names}
        extra = sum(bare_name(s) in bare for s in table.signature) + sum(k not in CORE_BODY_JOINTS for k in mapping)
        scores[table.name] = (sum(k in CORE_BODY_JOINTS for k in mapping), extra, -order)
    if convention is None:
        chosen = max(scores, key=scores.__getitem__)
        if sum(k in CORE_BODY_JOINTS for k in found[FUZZY]) > scores[chosen][0]:
            chosen = FUZZY
    else:
        chosen = convention
    mapping = found[chosen]
    return NameMatch(chosen, types.MappingProxyType({k: names[v] for k, v in mapping.items()}),
                     tuple(j for j in CORE_BODY_JOINTS if j not in mapping))


def _table_mapping(names: Sequence[str], table: NameTable) -> dict[str, int]:
    """VRoid body joint -> source joint index, for the table's joints found in `names`."""
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        index.setdefault(bare_name(name), i)
    out = {}
    for vroid, candidates in table.joints.items():
        hit = next((index[bare_name(c)] for c in candidates if bare_name(c) in index), None)
        if hit is not None and hit not in out.values():
            out[vroid] = hit
    return out


_FINGER_WORDS = ("thumb", "index", "middle", "ring", "pinky", "little", "finger")
_END_WORDS = ("end", "nub", "tip", "site", "top")
_TWIST_WORDS = ("twist", "roll")
_LIMB_WORDS = ("hand", "foot", "arm", "leg", "thumb", "finger", "hip", "shoulder", "collar", "elbow", "wrist",
               "knee", "ankle", "toe", "clavicle", "thigh", "calf", "upperarm", "forearm")
_SIDE_WORDS = {"l": "L", "left": "L", "r": "R", "right": "R"}
_TOKEN = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")


def _words(name: str) -> tuple[str | None, list[str]]:
    """(side "L", "R" or None, lower-case words other than side words and numbers) of a joint
    name, split at separators, camelCase and digits: "LeftForeArm", "lhand" (a side glued to a
    limb word), "thigh_l", "upperarm01.L" and "Bip01 L Thigh" all work."""
    side, words = None, []
    for token in _TOKEN.findall(re.split(r"[:|]", name)[-1]):
        token = token.lower()
        if token.isdigit():
            continue
        if token in _SIDE_WORDS:
            side = side or _SIDE_WORDS[token]
            continue
        glued = next((p for p in ("left", "right", "l", "r")
                      if token.startswith(p) and token[len(p):].startswith(_LIMB_WORDS)), None)
        if glued is not None:
            side = side or _SIDE_WORDS[glued]
            token = token[len(glued):]
        words.append(token)
    return side, words


class _Tree:
    """A source hierarchy as the fuzzy matcher reads it: sides, words and zero-pose places."""

    def __init__(self, names: Sequence[str], parents: np.ndarray, zero_positions: np.ndarray):
        self.parents = np.asarray(parents)
        self.pos = np.asarray(zero_positions, dtype=np.float64)
        parsed = [_words(n) for n in names]
        self.side = [side for side, _ in parsed]
        self.words = [words for _, words in parsed]
        self.core = ["".join(words) for words in self.words]
        self.depth = np.zeros(len(names), dtype=np.int64)
        for j in range(1, len(names)):
            self.depth[j] = self.depth[self.parents[j]] + 1

    def has(self, j: int, *parts: str) -> bool:
        return any(p in self.core[j] for p in parts)

    def plain(self, j: int) -> bool:
        """Not a finger, an end or a tip."""
        return not self.has(j, *_FINGER_WORDS, *_END_WORDS)

    def ancestors(self, j: int) -> list[int]:
        """Ancestors of j, nearest first."""
        out = []
        while self.parents[j] >= 0:
            j = int(self.parents[j])
            out.append(j)
        return out

    def below(self, j: int) -> list[int]:
        """Descendants of j, in index order."""
        return [d for d in range(j + 1, len(self.core)) if j in self.ancestors(d)]

    def apart(self, a: int, b: int) -> bool:
        return bool(np.linalg.norm(self.pos[a] - self.pos[b]) > MIN_BONE_M)

    def shallowest(self, candidates, pred) -> int | None:
        hits = [j for j in candidates if pred(j)]
        return min(hits, key=lambda j: (self.depth[j], j)) if hits else None

    def climb(self, start: int, pred) -> int | None:
        """The next limb joint above `start` among ancestors of the same side, past twist/roll
        joints and joints at start's place: the first one, or, if it satisfies `pred`, the top
        of the run of joints satisfying `pred` (a limb split into parts)."""
        run = None
        for a in self.ancestors(start):
            if self.side[a] != self.side[start]:
                break
            if self.has(a, *_TWIST_WORDS):
                continue
            if run is None:
                if not self.apart(a, start):
                    continue
                if not pred(a):
                    return a
                run = a
            elif pred(a):
                run = a
            else:
                break
        return run

    def clavicle(self, upper: int) -> int | None:
        """The nearest collar/clavicle ancestor of the same side, else the nearest one of the
        same side at another place."""
        same = []
        for a in self.ancestors(upper):
            if self.side[a] != self.side[upper]:
                break
            same.append(a)
        named = next((a for a in same if self.has(a, "collar", "clavicle")), None)
        return named if named is not None else next((a for a in same if self.apart(a, upper)), None)


def _is_upper_arm(tree: _Tree, j: int) -> bool:
    words = tree.words[j]
    return tree.has(j, "upperarm", "uparm") or (words[-1:] == ["arm"] and words[-2:-1] not in (["fore"], ["lower"]))


def _is_lower_leg(tree: _Tree, j: int) -> bool:
    words = tree.words[j]
    return tree.has(j, "calf", "shin", "knee", "lowerleg") or (
        words[-1:] == ["leg"] and words[-2:-1] not in (["up"], ["upper"]))


def fuzzy_mapping(names: Sequence[str], parents: np.ndarray, zero_positions: np.ndarray) -> dict[str, int]:
    """VRoid body joint -> joint index, found by words and structure. names: J joint names;
    parents: (J,) parent indices, parents first; zero_positions: (J, 3) joint positions in the
    zero pose (to tell joints sitting at their parent's place).

    Feet (foot/ankle), hands (hand/wrist) and the head are found by words and side (L/R/Left/Right,
    also glued as in CMU's "lhand"); the hips are the deepest hips/pelvis joint above both feet,
    else the feet's deepest common ancestor. Limbs are read up the hierarchy from the hand or foot
    within the joints of that side: the lower limb is the next joint at another place (past
    twist/roll joints), or the top of a run named forearm/lowerarm/elbow (calf/shin/knee/lowerleg/
    leg); the upper limb likewise above it (upperarm/arm; thigh/upleg/upperleg); the clavicle is
    the nearest collar/clavicle joint above, else the nearest one at another place. The neck is the
    first neck-named joint between hips and head not at its parent's place; the joints below it
    fill Spine, Chest, UpperChest (first, middle, last). Toes (toe/ball), hand tips (middle, else
    index, else finger) and the head top (top/end/nub) are looked for below foot, hand and head."""
    tree = _Tree(names, parents, zero_positions)
    count = len(names)
    ends = {}
    for side in "LR":
        sided = [j for j in range(count) if tree.side[j] == side]
        ends["foot", side] = tree.shallowest(
            sided, lambda j: tree.has(j, "foot", "ankle") and not tree.has(j, "toe") and tree.plain(j))
        ends["hand", side] = tree.shallowest(sided, lambda j: tree.has(j, "hand", "wrist") and tree.plain(j))
    feet = [ends["foot", s] for s in "LR" if ends["foot", s] is not None]
    hands = [ends["hand", s] for s in "LR" if ends["hand", s] is not None]
    limbs = feet if len(feet) == 2 else feet + hands
    out: dict[str, int] = {}
    if not limbs:
        return out
    common = set.intersection(*(set(tree.ancestors(j)) for j in limbs))
    if not common:
        return out
    named = [j for j in common if tree.side[j] is None and (tree.has(j, "hips", "pelvis") or tree.core[j] == "hip")]
    hips = max(named or common, key=lambda j: tree.depth[j])
    out[_HIPS] = hips

    head = tree.shallowest(tree.below(hips), lambda j: tree.side[j] is None and tree.has(j, "head") and tree.plain(j))
    if head is not None:
        out[_HEAD] = head
        path = [j for j in reversed(tree.ancestors(head)) if hips in tree.ancestors(j)]
        top = tree.shallowest([j for j in tree.below(head) if tree.apart(j, head)],
                              lambda j: tree.has(j, "top", "end", "nub"))
        if top is not None:
            out[_HEAD_TOP] = top
    elif len(hands) == 2:
        chest = max(set(tree.ancestors(hands[0])) & set(tree.ancestors(hands[1])), key=lambda j: tree.depth[j])
        path = [j for j in reversed([chest] + tree.ancestors(chest)) if hips in tree.ancestors(j)]
    else:
        path = []
    neck = next((j for j in path if tree.has(j, "neck") and tree.apart(j, int(tree.parents[j]))),
                next((j for j in reversed(path) if tree.has(j, "neck")), None))
    spine = [j for j in path[:path.index(neck) if neck is not None else len(path)] if not tree.has(j, "neck")]
    if neck is not None:
        out["J_Bip_C_Neck"] = neck
    if len(spine) >= 3:
        spine = [spine[0], spine[len(spine) // 2], spine[-1]]
    out.update(zip(_SPINE[:3], spine))

    for side in "LR":
        hand, foot = ends["hand", side], ends["foot", side]
        if hand is not None:
            out[f"J_Bip_{side}_Hand"] = hand
            lower = tree.climb(hand, lambda j: tree.has(j, "forearm", "lowerarm", "elbow"))
            upper = tree.climb(lower, lambda j: _is_upper_arm(tree, j)) if lower is not None else None
            clavicle = tree.clavicle(upper) if upper is not None else None
            for part, j in (("LowerArm", lower), ("UpperArm", upper), ("Shoulder", clavicle)):
                if j is not None:
                    out[f"J_Bip_{side}_{part}"] = j
            below = [j for j in tree.below(hand) if tree.apart(j, hand)]
            tip = next((t for t in (tree.shallowest(below, lambda j, w=w: tree.has(j, w))
                                    for w in ("middle", "index", "finger")) if t is not None), None)
            if tip is not None:
                out[f"J_Bip_{side}_HandTip_End"] = tip
        if foot is not None:
            out[f"J_Bip_{side}_Foot"] = foot
            lower = tree.climb(foot, lambda j: _is_lower_leg(tree, j))
            upper = (tree.climb(lower, lambda j: tree.has(j, "thigh", "upleg", "upperleg"))
                     if lower is not None else None)
            for part, j in (("LowerLeg", lower), ("UpperLeg", upper)):
                if j is not None:
                    out[f"J_Bip_{side}_{part}"] = j
            toe = tree.shallowest([j for j in tree.below(foot) if tree.apart(j, foot)],
                                  lambda j: tree.has(j, "toe", "ball") and not tree.has(j, *_END_WORDS))
            if toe is not None:
                out[f"J_Bip_{side}_ToeBase"] = toe
    taken: dict[int, str] = {}
    for vroid, j in list(out.items()):
        if j in taken:  # one source joint for two body joints: keep the first
            del out[vroid]
        else:
            taken[j] = vroid
    return out


def _zero_pose(motion: Motion) -> np.ndarray:
    """(J, 3) float64 joint positions with every rotation at identity (the BVH zero pose)."""
    offsets = motion.offsets.astype(np.float64)
    pos = np.empty_like(offsets)
    pos[0] = offsets[0]
    for j in range(1, len(pos)):
        pos[j] = pos[motion.parents[j]] + offsets[j]
    return pos


# ----------------------------------------------------------------------------------------------
# Retargeting


@dataclass(frozen=True)
class _Point:
    """A source point: `offset` (3,) in the frame of source joint `joint` (zero: the joint
    itself); `frame`: the source joint whose rotation carries the bone ending here (-1: world)."""

    joint: int
    offset: np.ndarray
    frame: int


@dataclass(frozen=True)
class _Plan:
    """How one target joint is turned. kind: "frame" (match two axes: `primary` exactly, then
    `secondary`) or "bone" (match `primary`, after the source's twist when `twist`). primary,
    secondary, guide: (from, to) body joint names; `guide` is the joint's bone, which its children
    measure their angle to for the twist rule (for the hips: towards the spine)."""

    kind: str
    primary: tuple[str, str]
    secondary: tuple[str, str] | None
    guide: tuple[str, str]
    twist: bool = False


class _Source:
    """The source's forward kinematics and its body points."""

    def __init__(self, motion: Motion, mapping: Mapping[str, int]):
        self.motion = motion
        world = motion.global_transforms().astype(np.float64)
        self.rot = world[..., :3, :3]        # (T, J, 3, 3)
        self.pos = world[..., :3, 3]         # (T, J, 3)
        self.zero = _zero_pose(motion)       # (J, 3)
        self.points = {name: _Point(j, np.zeros(3), int(motion.parents[j])) for name, j in mapping.items()}

    def world(self, name: str) -> np.ndarray:
        """(T, 3) world position of a point per frame."""
        p = self.points[name]
        return self.pos[:, p.joint] + self.rot[:, p.joint] @ p.offset

    def at_zero(self, name: str) -> np.ndarray:
        """(3,) position of a point in the zero pose."""
        p = self.points[name]
        return self.zero[p.joint] + p.offset

    def frame(self, joint: int) -> np.ndarray:
        """(T, 3, 3) world rotation of a source joint (identity for -1)."""
        return self.rot[:, joint] if joint >= 0 else np.broadcast_to(np.eye(3), self.rot.shape[:1] + (3, 3))


def retarget(source: Motion, target: Skeleton, in_place: bool = False, convention: str | None = None) -> RetargetResult:
    """Retarget `source` onto the rig `target`, whose joints include `J_Bip_C_Hips` and as many of
    the VRoid body joints as it has (e.g. `BODY_JOINTS` first, then hair and cloth joints). See the
    module docstring for the method. convention: as for `match_names` (None: detect). The result's
    Motion is over the target's joints, at the source's frames and frame rate."""
    if _HIPS not in target.names:
        raise DriveValueError(f"the target skeleton has no {_HIPS} joint (it needs the VRoid body joint names)")
    match = match_names(source, convention)
    if not match.mapping:
        shown = ", ".join(source.joint_names[:8])
        raise DriveValueError(f"no body joints recognised in the source's joints ({shown}, ...)")
    index = {name: i for i, name in enumerate(source.joint_names)}
    src = _Source(source, {vroid: index[name] for vroid, name in match.mapping.items()})
    rest = target.positions.astype(np.float64)
    tindex = {name: i for i, name in enumerate(target.names)}
    hips = tindex[_HIPS]
    _add_tips(src, target, tindex)
    plans = _plans(src, target, tindex)

    frames = source.frame_count
    world: list[np.ndarray] = []  # per joint (T, 3, 3); a joint that does not turn shares its parent's
    local = np.zeros((frames, len(target), 4))
    local[..., 0] = 1.0
    for j in range(len(target)):
        parent = np.broadcast_to(np.eye(3), (frames, 3, 3)) if target.parents[j] < 0 else world[target.parents[j]]
        plan = plans.get(target.names[j])
        world.append(parent if plan is None else _turn(plan, parent, src, rest, tindex))
        if plan is not None:
            local[:, j] = matrix_to_quat(np.swapaxes(parent, -1, -2) @ world[j])

    target_leg = _leg(lambda n: rest[tindex[n]], tindex) or leg_length(target.names, target.parents,
                                                                       rest_offsets(target))
    source_leg = _leg(src.at_zero, src.points) or leg_length(source.joint_names, source.parents, source.offsets)
    scale = float(target_leg / source_leg) if target_leg and source_leg else 1.0
    src_hips = src.world(_HIPS) if _HIPS in src.points else src.pos[:, 0]
    hips_at = rest[hips] + scale * (src_hips - src_hips[0])
    if in_place:
        hips_at[:, [0, 2]] = rest[hips, [0, 2]]
    root_at = hips_at - (rest[hips] - rest[0])  # the hips' ancestors keep their rest rotation
    foot_joints = {tindex[n] for n in (*_sided("Foot"), *_sided("ToeBase")) if n in tindex}
    feet = [j for j in range(len(target)) if foot_joints & {j, *_ancestors(target.parents, j)}]
    if feet:
        root_at[:, 1] += rest[feet, 1].min() - _posed_heights(target, world, root_at, feet).min()
    motion = skeleton_motion(target, local.astype(np.float32), root_at.astype(np.float32), source.fps)
    return RetargetResult(motion, match.convention, match.mapping, match.missing, scale)


def _posed_heights(target: Skeleton, world: Sequence[np.ndarray], root_at: np.ndarray, joints: list[int]) -> np.ndarray:
    """(T, n) heights of the target's `joints` posed by the world rotations `world` (per joint,
    (T, 3, 3)) with the root at root_at (T, 3): forward kinematics down to those joints only."""
    offsets = rest_offsets(target).astype(np.float64)
    needed = sorted({a for j in joints for a in (j, *_ancestors(target.parents, j))})
    at = {}
    for j in needed:
        p = target.parents[j]
        at[j] = root_at if p < 0 else at[p] + world[p] @ offsets[j]
    return np.stack([at[j][:, 1] for j in joints], axis=1)


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    out = []
    while parents[j] >= 0:
        j = int(parents[j])
        out.append(j)
    return out


def _incoming(parents: np.ndarray, positions: np.ndarray, j: int) -> np.ndarray | None:
    """(3,) vector to joint j from its nearest ancestor at another place, or None."""
    for a in _ancestors(parents, j):
        vec = positions[j] - positions[a]
        if np.linalg.norm(vec) > MIN_BONE_M:
            return vec
    return None


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (radians) between vectors a and b (3,)."""
    cos = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _add_tips(src: _Source, target: Skeleton, tindex: Mapping[str, int]) -> None:
    """Give the head and hands a source tip where no source joint was matched to it: the End
    Site, where it meets the incoming bone at about the target's angle (within
    TWIST_REST_TOLERANCE), else a virtual tip continuing the incoming bone, where the target's tip
    continues its own incoming bone."""
    rest = target.positions.astype(np.float64)
    for tip, base in _TIPS.items():
        if tip in src.points or base not in src.points or tip not in tindex or base not in tindex:
            continue
        joint = src.points[base].joint
        incoming = _incoming(src.motion.parents, src.zero, joint)
        target_in = _incoming(target.parents, rest, tindex[base])
        target_tip = rest[tindex[tip]] - rest[tindex[base]]
        if incoming is None or target_in is None or np.linalg.norm(target_tip) <= MIN_BONE_M:
            continue
        bend = _angle(target_in, target_tip)
        site = src.motion.end_sites.get(joint)
        if site is not None and np.linalg.norm(site) > MIN_BONE_M and \
                abs(_angle(incoming, site) - bend) < TWIST_REST_TOLERANCE:
            src.points[tip] = _Point(joint, site.astype(np.float64), joint)
        elif bend < TWIST_REST_TOLERANCE:
            src.points[tip] = _Point(joint, incoming, joint)


def _plans(src: _Source, target: Skeleton, tindex: Mapping[str, int]) -> dict[str, _Plan]:
    """Body joint name -> _Plan, for the target joints in the hips' subtree that can be turned."""
    rest = target.positions.astype(np.float64)
    hips = tindex[_HIPS]
    parents = target.parents

    def usable(a: str, b: str) -> bool:
        """Both skeletons have a and b, b below a in the target, and at different places."""
        return (a in tindex and b in tindex and a in src.points and b in src.points
                and tindex[a] in _ancestors(parents, tindex[b])
                and np.linalg.norm(rest[tindex[b]] - rest[tindex[a]]) > MIN_BONE_M
                and np.linalg.norm(src.at_zero(b) - src.at_zero(a)) > MIN_BONE_M)

    def vectors(pair: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
        """(3,) target rest and source zero-pose vectors of a (from, to) pair."""
        a, b = pair
        return rest[tindex[b]] - rest[tindex[a]], src.at_zero(b) - src.at_zero(a)

    def lateral(pair: tuple[str, str]) -> bool:
        """Both skeletons have a and b, at different places."""
        a, b = pair
        return (a in tindex and b in tindex and a in src.points and b in src.points
                and np.linalg.norm(rest[tindex[b]] - rest[tindex[a]]) > MIN_BONE_M
                and np.linalg.norm(src.at_zero(b) - src.at_zero(a)) > MIN_BONE_M)

    plans: dict[str, _Plan] = {}
    up = next(((_HIPS, g) for g in _SPINE if usable(_HIPS, g)), None)
    sides = (_UPPER_LEGS[1], _UPPER_LEGS[0])
    if _HIPS in src.points and up is not None and lateral(sides) and _frame_ok(vectors(sides)[0], vectors(up)[0]):
        plans[_HIPS] = _Plan("frame", sides, up, up)
    elif _HIPS in src.points and up is not None:
        plans[_HIPS] = _Plan("bone", up, None, up)
    for j in range(hips + 1, len(target)):
        name = target.names[j]
        if name not in src.points or hips not in _ancestors(parents, j):
            continue
        guide = next(((name, g) for g in _GUIDES.get(name, ()) if usable(name, g)), None)
        if guide is None:
            continue
        above = next((target.names[a] for a in _ancestors(parents, j) if target.names[a] in plans), None)
        twist = False
        if above is not None and src.points[name].frame >= 0:
            ref_t, ref_s = vectors(plans[above].guide)
            bone_t, bone_s = vectors(guide)
            twist = abs(_angle(ref_t, bone_t) - _angle(ref_s, bone_s)) < TWIST_REST_TOLERANCE
        plans[name] = _Plan("bone", guide, None, guide, twist)
    arms = next((pair for pair in ((_SHOULDERS[1], _SHOULDERS[0]), (_UPPER_ARMS[1], _UPPER_ARMS[0]))
                 if lateral(pair)), None)
    if arms is not None:
        shared = set(_ancestors(parents, tindex[arms[0]])) & set(_ancestors(parents, tindex[arms[1]]))
        chest = next((target.names[a] for a in sorted(shared, reverse=True) if target.names[a] in plans), _HIPS)
        if chest != _HIPS and _frame_ok(vectors(plans[chest].guide)[0], vectors(arms)[0]):
            plans[chest] = _Plan("frame", plans[chest].guide, arms, plans[chest].guide)
    return plans


def _frame_ok(primary: np.ndarray, secondary: np.ndarray) -> bool:
    """Whether two rest vectors (3,) are far enough from parallel to make a frame."""
    return bool(np.sin(_angle(primary, secondary)) > 0.1)


def _turn(plan: _Plan, parent: np.ndarray, src: _Source, rest: np.ndarray, tindex: Mapping[str, int]) -> np.ndarray:
    """(T, 3, 3) world rotation of one target joint, given its parent's world rotation (T, 3, 3)."""
    def rest_vec(pair):
        return rest[tindex[pair[1]]] - rest[tindex[pair[0]]]

    def src_vec(pair):
        return src.world(pair[1]) - src.world(pair[0])

    axis_t = rest_vec(plan.primary)
    axis_s = src_vec(plan.primary)
    if plan.twist:
        a, b = plan.guide
        relative = np.swapaxes(src.frame(src.points[a].frame), -1, -2) @ src.frame(src.points[b].frame)
        q = matrix_to_quat(relative)
        bone = src.at_zero(b) - src.at_zero(a)
        angle = 2.0 * np.arctan2(q[:, 1:] @ (bone / np.linalg.norm(bone)), q[:, 0])
        if np.median(np.abs(angle)) <= MAX_MEDIAN_TWIST:
            parent = parent @ _about(axis_t, angle)
    swung = _shortest(parent @ axis_t, axis_s) @ parent
    if plan.kind == "bone":
        return swung
    target_basis, _ = _basis(axis_t, rest_vec(plan.secondary))
    source_basis, ok = _basis(axis_s, src_vec(plan.secondary))
    return np.where(ok[:, None, None], source_basis @ target_basis.T, swung)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit vectors (..., 3), norms (...)) of v (..., 3); zero vectors stay zero."""
    norm = np.linalg.norm(v, axis=-1)
    return v / np.maximum(norm, 1e-12)[..., None], norm


def _basis(primary: np.ndarray, secondary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal frames (..., 3, 3), columns: primary, secondary made orthogonal to it, their
    cross product; and (...) bool, whether secondary was far enough from parallel (> ~6 degrees)."""
    e1, _ = _unit(primary)
    along = np.sum(secondary * e1, axis=-1, keepdims=True) * e1
    e2, norm = _unit(secondary - along)
    ok = norm > 0.1 * np.linalg.norm(secondary, axis=-1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1), ok


def _shortest(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(T, 3, 3) shortest rotations taking the directions u (T, 3) onto v (T, 3); identity where
    either is zero, a half turn about some perpendicular axis where they are opposite."""
    u, nu = _unit(u)
    v, nv = _unit(v)
    dot = np.sum(u * v, axis=-1)
    q = np.concatenate([(1.0 + dot)[:, None], np.cross(u, v)], axis=-1)
    helper = np.eye(3)[np.argmin(np.abs(u), axis=-1)]
    half_turn = np.concatenate([np.zeros_like(dot)[:, None], _unit(np.cross(u, helper))[0]], axis=-1)
    q = np.where((1.0 + dot < 1e-9)[:, None], half_turn, q)
    q = np.where(((nu > 1e-12) & (nv > 1e-12))[:, None], q, np.array([1.0, 0.0, 0.0, 0.0]))
    return quat_to_matrix(q)


def _about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by `angle` (T,) radians about the direction `axis` (3,)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _leg(at, names: Mapping[str, object]) -> float | None:
    """Mean over the sides of thigh + shin length (UpperLeg -> LowerLeg -> Foot), with `at`
    giving a body joint's (3,) position; None where no side has all three in `names`."""
    legs = []
    for side in "LR":
        chain = [f"J_Bip_{side}_{p}" for p in ("UpperLeg", "LowerLeg", "Foot")]
        if all(n in names for n in chain):
            pts = [at(n) for n in chain]
            legs.append(np.linalg.norm(pts[1] - pts[0]) + np.linalg.norm(pts[2] - pts[1]))
    return float(np.mean(legs)) if legs else None

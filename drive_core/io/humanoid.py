"""Name an imported skeleton's body joints with VRoid names, and find which way it faces.

Body names come from the first source that applies:

1. a VRM humanoid map (joint index -> VRM bone name, from the file's VRM extension);
2. VRoid names already in the file (`J_Bip_*`: kept);
3. Mixamo names (a `mixamorig*:` prefix, or at least `MIXAMO_MIN_MATCHES` exact Mixamo body
   names such as `Hips`, `LeftUpLeg`, `RightForeArm`);
4. a fuzzy reading of other names (`fuzzy_body_names`): keywords find the limbs and their side,
   the hierarchy finds the hips and the spine.

Facing (`facing_matrix`): the rig format and the rigger want +Y up, facing +Z, the character's
left hand at +X. VRM 0.x models face -Z by specification (turned 180° about Y); VRM 1.0 models
face +Z. Otherwise the direction from the feet to the toes gives the front; without toes the
character's left side (left minus right of paired limb joints) gives it as front = left × up.
The turn is about +Y only and is snapped to a multiple of 90°; with no usable joints the file
is kept as it is.
"""

from __future__ import annotations

import re
from typing import Mapping, Sequence

import numpy as np

from drive_core.skeleton import MIXAMO, VRM_HUMANOID, to_vroid_names

MIXAMO_MIN_MATCHES = 12

_FINGERS = {"Thumb": "Thumb", "Index": "Index", "Middle": "Middle", "Ring": "Ring", "Little": "Little"}
_VRM0_FINGER_PARTS = {"Proximal": 1, "Intermediate": 2, "Distal": 3}
_VRM1_THUMB_PARTS = {"Metacarpal": 1, "Proximal": 2, "Distal": 3}


def _vrm_bone_table(version: int) -> dict[str, str]:
    """VRM humanoid bone name -> VRoid name: body (drive_core.skeleton.VRM_HUMANOID), fingers, eyes."""
    table = {vrm: vroid for vroid, vrm in VRM_HUMANOID.items()}
    for side, word in (("L", "left"), ("R", "right")):
        table[f"{word}Eye"] = f"J_Adj_{side}_FaceEye"
        for finger in _FINGERS:
            parts = _VRM1_THUMB_PARTS if version == 1 and finger == "Thumb" else _VRM0_FINGER_PARTS
            for part, number in parts.items():
                table[f"{word}{finger}{part}"] = f"J_Bip_{side}_{finger}{number}"
    return table


def vrm_names(names: Sequence[str], bones: Mapping[int, str], version: int) -> list[str]:
    """Rename joints named by a VRM humanoid map `bones` (joint index -> VRM bone name, VRM
    `version` 0 or 1) to VRoid names; unmapped joints keep their names."""
    table = _vrm_bone_table(version)
    out = list(names)
    for joint, bone in bones.items():
        if bone in table:
            out[joint] = table[bone]
    return out


def is_mixamo(names: Sequence[str]) -> bool:
    bare = {n.split(":", 1)[1] if ":" in n else n for n in names}
    return (any(n.lower().startswith("mixamorig") for n in names)
            or len(bare & set(MIXAMO.values())) >= MIXAMO_MIN_MATCHES)


# ----------------------------------------------------------------------------- fuzzy names
_SIDE_TOKENS = {"left": "L", "l": "L", "right": "R", "r": "R"}
_NOISE_TOKENS = {"b", "j", "bip", "joint", "skeleton", "armature", "mixamorig", "def", "bone", "jnt", "root"}
#: Tokens that mark a joint as not one of the 22 core body joints.
_EXCLUDE_TOKENS = {"finger", "thumb", "index", "middle", "ring", "pinky", "little", "eye", "end", "tip", "brow",
                   "eyebrow", "lid", "lip", "jaw", "cheek", "mouth", "twist", "roll", "tail", "ptail", "hair", "ear",
                   "nose", "tongue", "teeth", "bust", "breast", "skirt", "ik", "pole", "target", "nub"}
#: (keyword in the joined tokens, limb, slot) in matching order: specific words before "arm"/"leg".
_LIMB_WORDS = (
    ("clavicle", "arm", "Shoulder"), ("collar", "arm", "Shoulder"), ("shoulder", "arm", "Shoulder"),
    ("upperarm", "arm", "UpperArm"), ("forearm", "arm", "LowerArm"), ("lowerarm", "arm", "LowerArm"),
    ("elbow", "arm", "LowerArm"), ("hand", "arm", "Hand"), ("wrist", "arm", "Hand"), ("palm", "arm", "Hand"),
    ("arm", "arm", None),
    ("thigh", "leg", "UpperLeg"), ("upleg", "leg", "UpperLeg"), ("upperleg", "leg", "UpperLeg"),
    ("hip", "leg", "UpperLeg"), ("calf", "leg", "LowerLeg"), ("shin", "leg", "LowerLeg"),
    ("knee", "leg", "LowerLeg"), ("lowerleg", "leg", "LowerLeg"), ("foot", "leg", "Foot"),
    ("ankle", "leg", "Foot"), ("toe", "leg", "ToeBase"), ("ball", "leg", "ToeBase"), ("leg", "leg", None),
)
#: The hips lie within this many times the upper legs' spacing of the legs' midpoint (rigs here:
#: 0.05 to 0.9); a common ancestor farther away is a root (Kenney minis: 1.07, at the floor).
HIPS_REACH = 1.0
#: Centre joint names that are the hips themselves (`_tokens` form).
_HIPS_TOKENS = {("C", "hips"), ("C", "hip"), ("C", "pelvis")}
_LIMB_SLOTS = {"arm": ("Shoulder", "UpperArm", "LowerArm", "Hand"), "leg": ("UpperLeg", "LowerLeg", "Foot", "ToeBase")}


def _tokens(name: str) -> tuple[str, str]:
    """(side "L"/"R"/"C", the joined lower-case tokens without side and noise) of a joint name."""
    words = [w.lower() for w in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", name)]
    if any(w in _EXCLUDE_TOKENS for w in words):
        return "C", ""
    sides = {_SIDE_TOKENS[w] for w in words if w in _SIDE_TOKENS}
    side = sides.pop() if len(sides) == 1 else "C"
    kept = [w for w in words if w not in _SIDE_TOKENS and w not in _NOISE_TOKENS and not w.isdigit()]
    return side, "".join(kept)


def _limb_slots(chain: list[int], slots: list[str | None], limb: str) -> dict[int, str]:
    """Slots for one side's limb chain (joints in depth order, their keyword slot or None)."""
    order = _LIMB_SLOTS[limb]
    if all(s is None for s in slots):  # "arm_1", "leg_2": by position; short arms have no shoulder
        return dict(zip(chain, order[1:] if limb == "arm" and len(chain) < 4 else order))
    out: dict[int, str] = {}
    for joint, slot in zip(chain, slots):
        if slot is not None and slot not in out.values():
            out[joint] = slot
    first = next(i for i, s in enumerate(slots) if s is not None)
    start = order.index(slots[first]) - first  # generic joints just before the first named one
    if start >= 0:
        out.update({chain[i]: order[start + i] for i in range(first)})
    return out


def _ancestors(joint: int, parents: np.ndarray) -> list[int]:
    """`joint` and its ancestors, nearest first."""
    out = []
    while joint >= 0:
        out.append(joint)
        joint = int(parents[joint])
    return out


def _common_ancestor(joints: list[int], parents: np.ndarray) -> int:
    common = set(_ancestors(joints[0], parents))
    for j in joints[1:]:
        common &= set(_ancestors(j, parents))
    return next((a for a in _ancestors(joints[0], parents) if a in common), -1)


def fuzzy_body_names(names: Sequence[str], parents: np.ndarray, positions: np.ndarray) -> dict[int, str]:
    """Joint index -> VRoid core body name, read from keywords and the hierarchy.

    Limbs: a side is `left`/`l`/`right`/`r` among the name's words; keywords give the slot
    (clavicle/collar/shoulder, upper arm, forearm/lower arm/elbow, hand/wrist/palm; thigh/up leg/
    upper leg/sided hip, calf/shin/knee/lower leg, foot/ankle, toe/ball). Joints named only
    `arm`/`leg` take slots by their order in the chain (three arm joints are upper arm, forearm,
    hand; leg joints fill upper leg, lower leg, foot, toes). Neck and head: `neck`/`head`
    words; a chain of neck joints without a head joint ends in the head. Hips: the nearest
    common ancestor of both upper legs and the neck (or head), or the first joint named hips or
    pelvis below it on the way to the neck (rigs whose legs hang from a root under the hips);
    none when that joint is farther than HIPS_REACH leg spacings from the upper legs (the spine
    still counts from it). Spine: the joints between hips and neck, without zero-length ones:
    one is Spine, two Spine and Chest, more give Spine (first), Chest (second last) and
    UpperChest (last). Fingers, eyes, ends, tails, twist bones and the like are never body
    joints.
    """
    parents = np.asarray(parents)
    depth = np.array([len(_ancestors(j, parents)) for j in range(len(names))])
    limbs: dict[tuple[str, str], list[tuple[int, str | None]]] = {}
    necks, heads = [], []
    for j in np.argsort(depth, kind="stable"):
        side, word = _tokens(names[j])
        if not word:
            continue
        if side == "C":
            if "neck" in word:
                necks.append(int(j))
            elif "head" in word:
                heads.append(int(j))
            continue
        for key, limb, slot in _LIMB_WORDS:
            if key in word:
                limbs.setdefault((side, limb), []).append((int(j), slot))
                break
    out: dict[int, str] = {}
    for (side, limb), members in limbs.items():
        chain, slots = [m[0] for m in members], [m[1] for m in members]
        out.update({j: f"J_Bip_{side}_{slot}" for j, slot in _limb_slots(chain, slots, limb).items()})
    neck = head = -1
    if heads:
        head = heads[0]
        above = [n for n in necks if n in _ancestors(head, parents)]
        neck = above[-1] if above else (necks[0] if necks else -1)
    elif necks:
        neck = necks[0]
        head = necks[-1] if len(necks) > 1 else -1
    for j, name in ((neck, "J_Bip_C_Neck"), (head, "J_Bip_C_Head")):
        if j >= 0 and j not in out:
            out[j] = name
    by_name = {v: k for k, v in out.items()}
    top = neck if neck in out else head if head in out else -1
    legs = [by_name.get(f"J_Bip_{s}_UpperLeg", -1) for s in "LR"]
    if top < 0 or min(legs) < 0:
        return out
    hips = _common_ancestor([*legs, top], parents)
    if hips < 0 or hips in out:
        return out
    above_top = _ancestors(top, parents)
    named = [j for j in reversed(above_top[1:above_top.index(hips) + 1]) if _tokens(names[j]) in _HIPS_TOKENS]
    if named:  # legs hung from a root below the hips (Root -> Hips -> spine, Root -> legs)
        hips = named[0]
    legs_mid, legs_apart = positions[legs].mean(axis=0), np.linalg.norm(positions[legs[0]] - positions[legs[1]])
    if np.linalg.norm(positions[hips] - legs_mid) <= HIPS_REACH * legs_apart:  # else a root, not the hips
        out[hips] = "J_Bip_C_Hips"
    extent = float(np.ptp(positions, axis=0).max()) if len(positions) else 0.0
    between = reversed(above_top[1:above_top.index(hips)])  # hips (exclusive) down to the neck (exclusive)
    path = [j for j in between if j not in out and np.linalg.norm(positions[j] - positions[parents[j]]) > 1e-3 * extent]
    spine = {1: ("Spine",), 2: ("Spine", "Chest")}.get(len(path), ("Spine", "Chest", "UpperChest"))
    picks = path[:2] if len(path) < 3 else [path[0], path[-2], path[-1]]
    out.update({j: f"J_Bip_C_{s}" for j, s in zip(picks, spine)})
    return out


def body_names(names: Sequence[str], parents: np.ndarray, positions: np.ndarray,
               vrm_bones: Mapping[int, str] | None = None, vrm_version: int = 0) -> tuple[list[str], str]:
    """Names with body joints renamed to VRoid names, and the source used: "vrm0"/"vrm1" (a
    humanoid map), "vroid", "mixamo", "fuzzy". A new name already taken by another joint is
    not applied (that joint keeps its own name)."""
    if vrm_bones:
        renamed, source = vrm_names(names, vrm_bones, vrm_version), f"vrm{vrm_version}"
    elif any(n.startswith("J_Bip_") for n in names):
        return list(names), "vroid"
    elif is_mixamo(names):
        renamed, source = to_vroid_names(names, "mixamo"), "mixamo"
    else:
        mapped = fuzzy_body_names(names, parents, positions)
        renamed, source = [mapped.get(i, n) for i, n in enumerate(names)], "fuzzy"
    taken = set(names)
    out = []
    for old, new in zip(names, renamed):
        if new != old and (new in taken or new in out):
            new = old
        out.append(new)
    return out, source


# ----------------------------------------------------------------------------- facing
def _yaw_matrix(quarter_turns: int) -> np.ndarray:
    """(4, 4) float32 rotation by quarter_turns × 90° about +Y (exact entries)."""
    c, s = ((1, 0), (0, 1), (-1, 0), (0, -1))[quarter_turns % 4]
    m = np.eye(4, dtype=np.float32)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m


def facing_matrix(names: Sequence[str], positions: np.ndarray, vrm_version: int | None) -> tuple[np.ndarray, str]:
    """(4, 4) float32 file -> normalised rotation about +Y and the rule that chose it (see the
    module docstring). names: VRoid body names where known; positions: (J, 3) file coordinates."""
    if vrm_version == 0:
        return _yaw_matrix(2), "vrm0 faces -Z: turned 180° about Y"
    if vrm_version == 1:
        return _yaw_matrix(0), "vrm1 faces +Z"
    pos = {n: np.asarray(p, dtype=np.float64) for n, p in zip(names, positions)}

    def diffs(pairs):
        return [pos[a] - pos[b] for a, b in pairs if a in pos and b in pos]

    toes = diffs((f"J_Bip_{s}_ToeBase", f"J_Bip_{s}_Foot") for s in "LR")
    sides = diffs((f"J_Bip_L_{p}", f"J_Bip_R_{p}") for p in ("Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg",
                                                            "LowerLeg", "Foot", "ToeBase"))
    forward, rule = None, "no feet, toes or paired limbs found: kept as in the file"
    if toes and np.hypot(*np.mean(toes, axis=0)[[0, 2]]) > 0:
        forward, rule = np.mean(toes, axis=0), "front = feet to toes"
    elif sides:
        left = np.mean(sides, axis=0)
        if np.hypot(left[0], left[2]) > 0:
            forward, rule = np.array([-left[2], 0.0, left[0]]), "front = left side × up"
    if forward is None:
        return _yaw_matrix(0), rule
    angle = np.arctan2(forward[0], forward[2])  # from +Z towards +X
    turns = -int(np.round(angle / (np.pi / 2)))
    return _yaw_matrix(turns), f"{rule}, turned {(turns % 4) * 90}° about Y"

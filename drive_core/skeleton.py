"""Skeletons: joint names, parents, rest positions and groups; the 25-joint body set; name maps.

Joint j's parent is `parents[j]` (-1 for a root) and always comes before it, so a forward pass
over the joints visits parents first and there can be no cycle.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from drive_core.errors import DriveValueError

GROUPS = ("body", "hair", "cloth", "accessory")

#: The body set the rigger predicts, in this order: the 22 core VRoid humanoid bones plus three
#: orientation ends (the top of the head and the tips of both hands, at the middle fingertip).
BODY_JOINTS: tuple[str, ...] = (
    "J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest", "J_Bip_C_Neck", "J_Bip_C_Head",
    "J_Bip_L_Shoulder", "J_Bip_L_UpperArm", "J_Bip_L_LowerArm", "J_Bip_L_Hand",
    "J_Bip_R_Shoulder", "J_Bip_R_UpperArm", "J_Bip_R_LowerArm", "J_Bip_R_Hand",
    "J_Bip_L_UpperLeg", "J_Bip_L_LowerLeg", "J_Bip_L_Foot", "J_Bip_L_ToeBase",
    "J_Bip_R_UpperLeg", "J_Bip_R_LowerLeg", "J_Bip_R_Foot", "J_Bip_R_ToeBase",
    "J_Bip_C_HeadTop_End", "J_Bip_L_HandTip_End", "J_Bip_R_HandTip_End",
)
#: The 22 core humanoid bones (the first 22 of BODY_JOINTS).
CORE_BODY_JOINTS = BODY_JOINTS[:22]
#: Parent of each BODY_JOINTS entry, as an index into BODY_JOINTS.
BODY_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 4, 3, 6, 7, 8, 3, 10, 11, 12, 0, 14, 15, 16, 0, 18, 19, 20, 5, 9, 13)


def _sided(table: dict[str, str]) -> dict[str, str]:
    """Expand {'UpperArm': 'leftUpperArm'}-style entries written with {S}/{s} for both sides."""
    out = {}
    for vroid, other in table.items():
        if "{S}" in vroid:
            for side, word in (("L", "Left"), ("R", "Right")):
                out[vroid.replace("{S}", side)] = other.replace("{Side}", word).replace("{side}", word.lower()).replace(
                    "{s}", side.lower())
        else:
            out[vroid] = other
    return out


#: VRoid name -> VRM humanoid bone name (VRM 0.x and 1.0 share these for the body set).
VRM_HUMANOID = _sided({
    "J_Bip_C_Hips": "hips", "J_Bip_C_Spine": "spine", "J_Bip_C_Chest": "chest", "J_Bip_C_UpperChest": "upperChest",
    "J_Bip_C_Neck": "neck", "J_Bip_C_Head": "head",
    "J_Bip_{S}_Shoulder": "{side}Shoulder", "J_Bip_{S}_UpperArm": "{side}UpperArm",
    "J_Bip_{S}_LowerArm": "{side}LowerArm", "J_Bip_{S}_Hand": "{side}Hand",
    "J_Bip_{S}_UpperLeg": "{side}UpperLeg", "J_Bip_{S}_LowerLeg": "{side}LowerLeg",
    "J_Bip_{S}_Foot": "{side}Foot", "J_Bip_{S}_ToeBase": "{side}Toes",
})
#: VRoid name -> Mixamo name (without the "mixamorig:" prefix).
MIXAMO = _sided({
    "J_Bip_C_Hips": "Hips", "J_Bip_C_Spine": "Spine", "J_Bip_C_Chest": "Spine1", "J_Bip_C_UpperChest": "Spine2",
    "J_Bip_C_Neck": "Neck", "J_Bip_C_Head": "Head", "J_Bip_C_HeadTop_End": "HeadTop_End",
    "J_Bip_{S}_Shoulder": "{Side}Shoulder", "J_Bip_{S}_UpperArm": "{Side}Arm",
    "J_Bip_{S}_LowerArm": "{Side}ForeArm", "J_Bip_{S}_Hand": "{Side}Hand",
    "J_Bip_{S}_UpperLeg": "{Side}UpLeg", "J_Bip_{S}_LowerLeg": "{Side}Leg",
    "J_Bip_{S}_Foot": "{Side}Foot", "J_Bip_{S}_ToeBase": "{Side}ToeBase",
})
#: VRoid name -> MakeHuman game_engine rig name.
MAKEHUMAN_GAME_ENGINE = _sided({
    "J_Bip_C_Hips": "pelvis", "J_Bip_C_Spine": "spine_01", "J_Bip_C_Chest": "spine_02",
    "J_Bip_C_UpperChest": "spine_03", "J_Bip_C_Neck": "neck_01", "J_Bip_C_Head": "head",
    "J_Bip_{S}_Shoulder": "clavicle_{s}", "J_Bip_{S}_UpperArm": "upperarm_{s}",
    "J_Bip_{S}_LowerArm": "lowerarm_{s}", "J_Bip_{S}_Hand": "hand_{s}",
    "J_Bip_{S}_UpperLeg": "thigh_{s}", "J_Bip_{S}_LowerLeg": "calf_{s}",
    "J_Bip_{S}_Foot": "foot_{s}", "J_Bip_{S}_ToeBase": "ball_{s}",
})

#: Convention name -> {VRoid name: that convention's name}.
NAME_MAPS = {"vrm": VRM_HUMANOID, "mixamo": MIXAMO, "makehuman": MAKEHUMAN_GAME_ENGINE}


def to_vroid_names(names: Sequence[str], convention: str) -> list[str]:
    """Rename joints of `convention` ("vrm", "mixamo", "makehuman") to VRoid names where a
    mapping exists; other names are kept. A "mixamorig:" (or "mixamorig1:") prefix is ignored."""
    if convention not in NAME_MAPS:
        raise DriveValueError(f"unknown naming convention {convention!r}: use one of {', '.join(NAME_MAPS)}")
    inverse = {other: vroid for vroid, other in NAME_MAPS[convention].items()}
    out = []
    for name in names:
        bare = name.split(":", 1)[1] if convention == "mixamo" and ":" in name else name
        out.append(inverse.get(bare, name))
    return out


_HAIR_WORDS = ("hair", "bangs", "ponytail", "ptail", "braid", "twintail")
_CLOTH_WORDS = ("skirt", "coat", "sleeve", "ribbon", "cape", "dress", "cloth", "bust", "hood", "robe")
_ACCESSORY_WORDS = ("tail", "wing", "accessory")


def group_from_name(name: str) -> str:
    """Guess a joint's group from its name: hair, cloth (skirt, coat, sleeve, ribbon, cape,
    dress, bust...), accessory (tails, ears, wings, `J_Opt_`), otherwise body."""
    lower = name.lower()
    words = {w.lower() for w in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])", name)}
    if any(w in lower for w in _HAIR_WORDS):
        return "hair"
    if any(w in lower for w in _CLOTH_WORDS):
        return "cloth"
    if name.startswith("J_Opt_") or words & {"ear", "ears"} or any(w in lower for w in _ACCESSORY_WORDS):
        return "accessory"
    return "body"


@dataclass(frozen=True)
class Skeleton:
    """names: J joint names (unique). parents: (J,) int32, parent index or -1, always < own index.
    positions: (J, 3) float32 rest-pose joint heads. groups: J entries of GROUPS."""

    names: tuple[str, ...]
    parents: np.ndarray
    positions: np.ndarray
    groups: tuple[str, ...]

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "groups", tuple(str(g) for g in self.groups))
        parents = np.asarray(self.parents)
        positions = np.asarray(self.positions, dtype=np.float32)
        j = len(self.names)
        if parents.shape != (j,) or positions.shape != (j, 3) or len(self.groups) != j:
            raise DriveValueError(
                f"skeleton arrays disagree: {j} names, parents {parents.shape}, positions {positions.shape}, "
                f"{len(self.groups)} groups")
        if j and not np.issubdtype(parents.dtype, np.integer):
            raise DriveValueError("skeleton parents must be integers")
        parents = parents.astype(np.int32)
        if len(set(self.names)) != j:
            dupes = sorted({n for n in self.names if self.names.count(n) > 1})
            raise DriveValueError(f"duplicate joint names: {', '.join(dupes[:5])}")
        bad = [i for i in range(j) if not -1 <= parents[i] < i]
        if bad:
            i = bad[0]
            raise DriveValueError(
                f"joint {i} ({self.names[i]}) has parent {parents[i]}: parents must be -1 or come before their children")
        if not np.all(np.isfinite(positions)):
            raise DriveValueError("skeleton positions contain NaN or infinity")
        unknown = sorted(set(self.groups) - set(GROUPS))
        if unknown:
            raise DriveValueError(f"unknown joint groups {unknown}: use {', '.join(GROUPS)}")
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "positions", positions)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise DriveValueError(f"no joint named {name!r}") from None

    def bones(self) -> np.ndarray:
        """(B, 2) int32 (parent, child) pairs, one per non-root joint."""
        child = np.flatnonzero(self.parents >= 0)
        return np.stack([self.parents[child], child], axis=1).astype(np.int32)

    def children(self, joint: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == joint)]

    def group_mask(self, group: str) -> np.ndarray:
        """(J,) bool: joints in `group`."""
        return np.array([g == group for g in self.groups], dtype=bool)

    def transformed(self, matrix: np.ndarray) -> "Skeleton":
        """Positions mapped by an affine (4, 4) matrix."""
        m = np.asarray(matrix, dtype=np.float64)
        pos = self.positions.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        return Skeleton(self.names, self.parents, pos, self.groups)

    def subset(self, keep: np.ndarray) -> tuple["Skeleton", np.ndarray]:
        """Keep joints where `keep` (J,) bool is set; a dropped joint's children attach to its
        nearest kept ancestor. Returns the skeleton and old -> new indices (J,) (-1 dropped)."""
        keep = np.asarray(keep, dtype=bool)
        remap = np.full(len(self), -1, dtype=np.int64)
        remap[keep] = np.arange(int(keep.sum()))
        parents = []
        for old in np.flatnonzero(keep):
            p = self.parents[old]
            while p >= 0 and not keep[p]:
                p = self.parents[p]
            parents.append(remap[p] if p >= 0 else -1)
        idx = np.flatnonzero(keep)
        sk = Skeleton(tuple(self.names[i] for i in idx), np.array(parents, dtype=np.int32),
                      self.positions[idx], tuple(self.groups[i] for i in idx))
        return sk, remap

    @staticmethod
    def from_parent_names(names: Sequence[str], parent_names: Sequence[str | None], positions: np.ndarray,
                          groups: Sequence[str] | None = None) -> "Skeleton":
        """Build from parent *names* in any order (None for roots), sorting joints so parents
        come first (stable: siblings keep their order). A cycle raises DriveValueError."""
        names = list(names)
        index = {n: i for i, n in enumerate(names)}
        missing = [p for p in parent_names if p is not None and p not in index]
        if missing:
            raise DriveValueError(f"parent joints not in the skeleton: {', '.join(sorted(set(missing))[:5])}")
        order: list[int] = []
        state = [0] * len(names)  # 0 new, 1 on the stack, 2 placed
        for start in range(len(names)):
            chain = []
            j = start
            while j is not None and state[j] == 0:
                state[j] = 1
                chain.append(j)
                p = parent_names[j]
                j = index[p] if p is not None else None
            if j is not None and state[j] == 1:
                raise DriveValueError(f"joint hierarchy has a cycle through {names[j]!r}")
            for k in reversed(chain):
                state[k] = 2
                order.append(k)
        new_index = {old: new for new, old in enumerate(order)}
        parents = [new_index[index[parent_names[o]]] if parent_names[o] is not None else -1 for o in order]
        pos = np.asarray(positions, dtype=np.float32)[order]
        groups = [group_from_name(n) for n in names] if groups is None else list(groups)
        return Skeleton(tuple(names[o] for o in order), np.array(parents, dtype=np.int32), pos,
                        tuple(groups[o] for o in order))

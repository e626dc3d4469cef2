"""Super-deformed ("chibi") proportions for synthetic characters.

Game and toy characters (KayKit, Kenney's mini characters and the like) have a head up to half
of their height over a short, thick body with stubby limbs; MakeHuman's proportion targets stop
far short of that. A character built in the T-pose is deformed as a whole instead: each joint
gets a linear map of its region (a uniform scale of the head, lengths along the bone and a girth
across it for the torso, arms and legs), the joints follow their parents' maps so the bones stay
connected, and the mesh follows by blending its joints' maps with its own dense skin weights
(linear blend skinning with scales). The result is the character's new rest pose, feet on the
ground, scaled back to its height.

In the T-pose the arms lie along ±X and the legs along -Y, so "along the bone" is X for the
shoulders and arms and Y for the torso, neck and legs (VRoid names, drive_core.skeleton).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.pose import blend_dense
from drive_core.skeleton import Skeleton

#: Body joint -> the region whose map it and the joints hanging from it (hair on the head,
#: sleeves on an arm...) take, unless a secondary group says otherwise (region_of).
REGIONS = {
    "J_Bip_C_Hips": "torso", "J_Bip_C_Spine": "torso", "J_Bip_C_Chest": "torso", "J_Bip_C_UpperChest": "torso",
    "J_Bip_C_Neck": "neck", "J_Bip_C_Head": "head", "J_Bip_C_HeadTop_End": "head",
    **{f"J_Bip_{s}_{name}": region for s in "LR" for name, region in (
        ("Shoulder", "shoulder"), ("UpperArm", "arm"), ("LowerArm", "arm"), ("Hand", "arm"), ("HandTip_End", "arm"),
        ("UpperLeg", "leg"), ("LowerLeg", "leg"), ("Foot", "foot"), ("ToeBase", "foot"))},
}


@dataclass(frozen=True)
class Proportions:
    """Scales relative to the built character (1 keeps it). head: the head and everything on
    it, uniformly, about the head joint. neck, torso, arms, legs: bone lengths of those parts.
    girth: thickness across the torso, arms and legs (the head keeps its own shape)."""

    head: float = 1.0
    neck: float = 1.0
    torso: float = 1.0
    arms: float = 1.0
    legs: float = 1.0
    girth: float = 1.0

    def region_maps(self) -> dict[str, np.ndarray]:
        """Region name -> (3, 3) linear map of that region (see REGIONS and region_of)."""
        g = self.girth
        return {"head": self.head * np.eye(3), "neck": np.diag([1.0, self.neck, 1.0]),
                "torso": np.diag([g, self.torso, g]), "shoulder": np.diag([1.0, g, g]),
                "arm": np.diag([self.arms, g, g]), "leg": np.diag([g, self.legs, g]), "foot": np.diag([g, 1.0, g]),
                # clothes hanging from the torso (skirts, capes) shorten with the legs they cover,
                # and hair hanging below the head with the body it hangs along
                "hanging": np.diag([g, min(self.torso, self.legs), g]),
                "long hair": np.diag([self.head, min(self.torso, self.legs), self.head])}


def region_of(skeleton: Skeleton) -> list[str]:
    """Each joint's region: a body joint's own (REGIONS); any other joint takes its parent's,
    except cloth hanging from the torso ("hanging") and a joint on the head below the head
    joint ("long hair")."""
    regions: list[str] = []
    head_y = skeleton.positions[skeleton.names.index("J_Bip_C_Head"), 1] if "J_Bip_C_Head" in skeleton.names else np.inf
    for j, name in enumerate(skeleton.names):
        parent = int(skeleton.parents[j])
        if name in REGIONS:
            regions.append(REGIONS[name])
        elif parent < 0:
            regions.append("torso")
        else:
            inherited = regions[parent]
            if skeleton.groups[j] == "cloth" and inherited in ("torso", "hanging"):
                inherited = "hanging"
            elif inherited in ("head", "long hair") and skeleton.positions[j, 1] < head_y:
                inherited = "long hair"
            regions.append(inherited)
    return regions


def deform_character(vertices: np.ndarray, weights: np.ndarray, skeleton: Skeleton,
                     proportions: Proportions) -> tuple[np.ndarray, Skeleton]:
    """Vertices (V, 3) with dense skin weights (V, J) over `skeleton` (J joints, T-pose, parents
    before children) -> (deformed vertices (V, 3) float32, the skeleton at its new joint
    positions), scaled about the origin back to the input's height (top of the vertices) and
    shifted so the lowest vertex is at y = 0.

    Joint j's map is A_j(x) = L_j (x - p_j) + p'_j with L_j its region's map, p_j its position
    and p'_j = A_parent(p_j): every joint stays where its parent's region puts it."""
    maps = proportions.region_maps()
    linear = np.stack([maps[r] for r in region_of(skeleton)])               # (J, 3, 3)
    rest = skeleton.positions.astype(np.float64)
    moved = rest.copy()
    for j, parent in enumerate(skeleton.parents):
        if parent >= 0:
            moved[j] = linear[parent] @ (rest[j] - rest[parent]) + moved[parent]
    bones = np.tile(np.eye(4), (len(linear), 1, 1))
    bones[:, :3, :3] = linear
    bones[:, :3, 3] = moved - np.einsum("jab,jb->ja", linear, rest)
    out = blend_dense(vertices, weights, bones)
    lo = out[:, 1].min()
    scale = (vertices[:, 1].max() - vertices[:, 1].min()) / max(out[:, 1].max() - lo, 1e-9)
    lift = np.array([0.0, lo, 0.0])
    out, moved = (out - lift) * scale, (moved - lift) * scale
    return out.astype(np.float32), Skeleton(skeleton.names, skeleton.parents, moved.astype(np.float32), skeleton.groups)


#: (field, (lo, hi)) for each Proportions field of a super-deformed character: heads 1.3 to 3.6
#: times the built one over bodies 0.35 to 0.95 as long and up to 1.5 times as thick, from a
#: head of a fifth of the height to toy figures whose head is over half of it.
CHIBI_SPANS = (("head", (1.3, 3.6)), ("neck", (0.1, 0.8)), ("torso", (0.5, 0.95)), ("arms", (0.45, 0.95)),
               ("legs", (0.35, 0.95)), ("girth", (1.0, 1.5)))


def draw_proportions(rng: np.random.Generator, spans: tuple = CHIBI_SPANS) -> Proportions:
    """Uniform draws of each field within its span, in the order of `spans`."""
    return Proportions(**{name: float(rng.uniform(lo, hi)) for name, (lo, hi) in spans})

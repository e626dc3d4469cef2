"""Name tables: which joint of each naming convention is which VRoid body joint.

Each `NameTable` maps VRoid body joints (`drive_core.skeleton.BODY_JOINTS`, the 22 core bones plus
the orientation ends `J_Bip_C_HeadTop_End` and `J_Bip_{L,R}_HandTip_End`) to candidate source
names, tried in order. Names are compared without case and without a namespace prefix (anything up
to the last ":" or "|", so "mixamorig:Hips", "mixamorig1:Hips" and "Character1:Hips" are all
"Hips"; a "mixamorig_" / "mixamorig1_" prefix is dropped too, as some exporters write it).
`signature` lists names that map to no body joint but identify the convention (CMU's
`LHipJoint`, Bandai's `joint_Root`); they break ties when two tables match as many body joints.

The tables were checked against real clips of each convention:

* `biovision` (Biovision classic, also the A-Frame VRM samples, mocapbank and the assimp boxing
  clip): Hips > [Ab] > Chest > [Chest2] > Neck > Head; LeftCollar is the clavicle and
  **LeftShoulder the upper arm**, then LeftElbow, LeftWrist; LeftHip is the thigh, LeftKnee,
  LeftAnkle, [LeftToes].
* `cmu_3dsmax` (cgspeed's 3dsMax-friendly CMU, cmu_131_*): Hips > lowerback > Chest > Chest2 >
  lowerneck > Neck > Head; LHipJoint > LeftHip (thigh) > LeftKnee > LeftAnkle > LeftToe;
  LeftCollar (clavicle) > LeftShoulder (**upper arm**) > LeftElbow > LeftWrist > lhand > LFingers.
  `lowerneck` sits at the top of Chest2 with a zero offset, so `Neck` is the neck.
* `cmu_mb` (cgspeed's MotionBuilder-friendly CMU, also the xia, dme and assimp cmu_01_01 clips and
  MakeHuman's cmu_mb rig): Hips > LowerBack > Spine > Spine1 > Neck > Neck1 > Head;
  LHipJoint > LeftUpLeg > LeftLeg > LeftFoot > LeftToeBase; LeftShoulder (clavicle) > LeftArm >
  LeftForeArm > LeftHand > LeftFingerBase > LeftHandIndex1 (or LFingers). `Neck` sits at the
  top of Spine1 with a zero offset, so `Neck1` is the neck and `LowerBack` (at the hips) starts
  the lower back.
* `mixamo`: Hips > Spine > Spine1 > Spine2 > Neck > Head > HeadTop_End; LeftShoulder > LeftArm >
  LeftForeArm > LeftHand > LeftHandMiddle1; LeftUpLeg > LeftLeg > LeftFoot > LeftToeBase. The
  unprefixed MotionBuilder-style clip from pymo (Hips > Spine > Head, LeftHand_End) also reads as
  Mixamo.
* `bandai` (Bandai-Namco research motions): joint_Root > Hips > Spine > Chest > Neck > Head;
  Shoulder_L > UpperArm_L > LowerArm_L > Hand_L; UpperLeg_L > LowerLeg_L > Foot_L > Toes_L, with
  no finger or head-top joint (the End Sites are zero in some of the files, e.g. walk).
* `vroid`, `vrm` (VRM humanoid bone names), `mixamo` and `makehuman` start from the maps in
  `drive_core.skeleton`; this module adds hand-tip candidates and, for MakeHuman, the default
  163-joint rig's names (its upper arm and forearm are split in two: the upper halves are mapped).
"""

from __future__ import annotations

import re
import types
from dataclasses import dataclass
from typing import Mapping

from drive_core.skeleton import BODY_JOINTS, MAKEHUMAN_GAME_ENGINE, MIXAMO, VRM_HUMANOID

_NAMESPACE = re.compile(r"^(?:.*[:|])?(?:mixamorig\d*_)?", re.IGNORECASE)


def bare_name(name: str) -> str:
    """`name` without a namespace prefix ("mixamorig:", "mixamorig1:", "Armature|", "mixamorig_"),
    lower-cased: the form name tables compare."""
    return _NAMESPACE.sub("", name, count=1).lower()


@dataclass(frozen=True)
class NameTable:
    """name: the convention. joints: VRoid body joint -> candidate source names, in order of
    preference. signature: source names of this convention that are no body joint."""

    name: str
    joints: Mapping[str, tuple[str, ...]]
    signature: tuple[str, ...]


_SIDES = (("L", {"{S}": "L", "{s}": "l", "{Side}": "Left", "{side}": "left"}),
          ("R", {"{S}": "R", "{s}": "r", "{Side}": "Right", "{side}": "right"}))


def _fill(template: str, words: dict[str, str]) -> str:
    for key, word in words.items():
        template = template.replace(key, word)
    return template


def _table(name: str, joints: dict[str, str | tuple[str, ...]], signature: tuple[str, ...] = (),
           base: Mapping[str, str] | None = None) -> NameTable:
    """A NameTable from entries keyed by short VRoid names ("C_Hips", "{S}_UpperArm") whose
    candidates may use {S}/{s}/{Side}/{side} for L/l/Left/left and R/r/Right/right. `base`
    (full VRoid name -> name, e.g. drive_core.skeleton.MIXAMO) gives each joint's first candidate;
    the entries add further ones."""
    out: dict[str, tuple[str, ...]] = {vroid: (other,) for vroid, other in (base or {}).items()}
    for short, candidates in joints.items():
        candidates = (candidates,) if isinstance(candidates, str) else candidates
        sides = _SIDES if "{S}" in short else ((None, {}),)
        for side, words in sides:
            full = "J_Bip_" + (short.replace("{S}", side) if side else short)
            out[full] = out.get(full, ()) + tuple(_fill(c, words) for c in candidates)
    sig = tuple(dict.fromkeys(_fill(s, words) for s in signature for _, words in _SIDES))
    return NameTable(name, types.MappingProxyType(out), sig)


#: The tables, in order of preference when two match equally well.
TABLES: tuple[NameTable, ...] = (
    _table("vroid", {"{S}_HandTip_End": "J_Bip_{S}_Middle1"},
           ("J_Bip_{S}_Thumb1", "J_Bip_{S}_Index1", "J_Adj_{S}_FaceEye"), base={n: n for n in BODY_JOINTS}),
    _table("vrm", {"{S}_HandTip_End": "{side}MiddleProximal"},
           ("{side}Eye", "jaw", "{side}ThumbProximal", "{side}IndexProximal"), base=VRM_HUMANOID),
    _table("mixamo", {"{S}_HandTip_End": ("{Side}HandMiddle1", "{Side}HandIndex1", "{Side}Hand_End")},
           ("{Side}Eye", "{Side}HandThumb1", "{Side}HandRing1", "{Side}HandPinky1", "{Side}Toe_End"), base=MIXAMO),
    _table("bandai", {
        "C_Hips": "Hips", "C_Spine": "Spine", "C_Chest": "Chest", "C_Neck": "Neck", "C_Head": "Head",
        "{S}_Shoulder": "Shoulder_{S}", "{S}_UpperArm": "UpperArm_{S}", "{S}_LowerArm": "LowerArm_{S}",
        "{S}_Hand": "Hand_{S}", "{S}_UpperLeg": "UpperLeg_{S}", "{S}_LowerLeg": "LowerLeg_{S}",
        "{S}_Foot": "Foot_{S}", "{S}_ToeBase": "Toes_{S}"},
        ("joint_Root",)),
    _table("biovision", {
        "C_Hips": "Hips", "C_Spine": ("Ab", "Abdomen"), "C_Chest": "Chest", "C_UpperChest": "Chest2",
        "C_Neck": "Neck", "C_Head": "Head",
        "{S}_Shoulder": "{Side}Collar", "{S}_UpperArm": "{Side}Shoulder", "{S}_LowerArm": "{Side}Elbow",
        "{S}_Hand": "{Side}Wrist", "{S}_UpperLeg": "{Side}Hip", "{S}_LowerLeg": "{Side}Knee",
        "{S}_Foot": "{Side}Ankle", "{S}_ToeBase": ("{Side}Toes", "{Side}Toe")}),
    _table("cmu_3dsmax", {
        "C_Hips": "Hips", "C_Spine": "lowerback", "C_Chest": "Chest", "C_UpperChest": "Chest2",
        "C_Neck": "Neck", "C_Head": "Head",
        "{S}_Shoulder": "{Side}Collar", "{S}_UpperArm": "{Side}Shoulder", "{S}_LowerArm": "{Side}Elbow",
        "{S}_Hand": "{Side}Wrist", "{S}_HandTip_End": "{S}Fingers",
        "{S}_UpperLeg": "{Side}Hip", "{S}_LowerLeg": "{Side}Knee", "{S}_Foot": "{Side}Ankle",
        "{S}_ToeBase": "{Side}Toe"},
        ("{S}HipJoint", "lowerneck", "{s}hand", "{S}Thumb")),
    _table("cmu_mb", {
        "C_Hips": "Hips", "C_Spine": "LowerBack", "C_Chest": "Spine", "C_UpperChest": "Spine1",
        "C_Neck": "Neck1", "C_Head": "Head",
        "{S}_Shoulder": "{Side}Shoulder", "{S}_UpperArm": "{Side}Arm", "{S}_LowerArm": "{Side}ForeArm",
        "{S}_Hand": "{Side}Hand", "{S}_HandTip_End": ("{Side}HandIndex1", "{S}Fingers", "{Side}HandFinger1"),
        "{S}_UpperLeg": "{Side}UpLeg", "{S}_LowerLeg": "{Side}Leg", "{S}_Foot": "{Side}Foot",
        "{S}_ToeBase": "{Side}ToeBase"},
        ("{S}HipJoint", "Neck", "{Side}FingerBase", "{S}Thumb")),
    _table("makehuman", {  # after the game_engine names: the default 163-joint rig's
        "C_Hips": "root", "C_Spine": "spine05", "C_Chest": "spine03", "C_UpperChest": "spine01",
        "C_Neck": "neck01", "{S}_Shoulder": "clavicle.{S}", "{S}_UpperArm": "upperarm01.{S}",
        "{S}_LowerArm": "lowerarm01.{S}", "{S}_Hand": "wrist.{S}", "{S}_HandTip_End": ("middle_01_{s}", "finger3-1.{S}"),
        "{S}_UpperLeg": "upperleg01.{S}", "{S}_LowerLeg": "lowerleg01.{S}", "{S}_Foot": "foot.{S}",
        "{S}_ToeBase": "toe1-1.{S}"},
        ("Root", "index_01_{s}", "shoulder01.{S}", "upperarm02.{S}", "spine04", "neck02", "pelvis.{S}"),
        base=MAKEHUMAN_GAME_ENGINE),
)

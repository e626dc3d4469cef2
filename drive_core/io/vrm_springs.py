"""Spring-bone settings a VRM file carries, as per-chain SpringParams keyed by the chain's first joint.

* VRM 0.x: `extensions.VRM.secondaryAnimation.boneGroups[]`, each with stiffiness (sic),
  dragForce, gravityPower, gravityDir {x, y, z}, hitRadius and `bones`: the nodes whose
  subtrees the group simulates.
* VRM 1.0: `extensions.VRMC_springBone.springs[]`, each a list of `joints` with per-joint
  stiffness, dragForce, gravityPower, gravityDir [x, y, z], hitRadius; the first joint's
  values stand for the chain.

gravityDir is taken as given, in the file's frame (it is (0, -1, 0) in practically every file).
Entries naming nodes that are not joints of the rig, or with values SpringParams refuses, are
skipped with a warning: spring settings are a refinement, never a reason to refuse a character.
"""

from __future__ import annotations

import warnings
from typing import Mapping

from drive_core.spring_params import SpringParams
from drive_core.errors import DriveValueError


def _params(stiffness, drag, gravity_power, gravity_dir, hit_radius) -> SpringParams:
    values = dict(stiffness=stiffness, drag=drag, gravity_power=gravity_power, hit_radius=hit_radius)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values.values()):
        raise DriveValueError(f"non-numeric spring values {values}")
    return SpringParams(**{k: float(v) for k, v in values.items()}, gravity_dir=tuple(float(v) for v in gravity_dir))


def _vrm0(ext: dict) -> list[tuple[int, dict]]:
    groups = ((ext.get("VRM") or {}).get("secondaryAnimation") or {}).get("boneGroups") or []
    out = []
    for g in groups:
        d = g.get("gravityDir") or {"x": 0, "y": -1, "z": 0}
        values = dict(stiffness=g.get("stiffiness", g.get("stiffness", 1.0)), drag=g.get("dragForce", 0.4),
                      gravity_power=g.get("gravityPower", 0.0), gravity_dir=(d.get("x", 0), d.get("y", -1), d.get("z", 0)),
                      hit_radius=g.get("hitRadius", 0.02))
        out.extend((node, values) for node in g.get("bones") or [])
    return out


def _vrm1(ext: dict) -> list[tuple[int, dict]]:
    springs = (ext.get("VRMC_springBone") or {}).get("springs") or []
    out = []
    for s in springs:
        joints = s.get("joints") or []
        if not joints:
            continue
        j = joints[0]
        out.append((j.get("node"), dict(stiffness=j.get("stiffness", 1.0), drag=j.get("dragForce", 0.5),
                                        gravity_power=j.get("gravityPower", 0.0),
                                        gravity_dir=tuple(j.get("gravityDir", (0.0, -1.0, 0.0))),
                                        hit_radius=j.get("hitRadius", 0.0))))
    return out


def vrm_springs(extensions, joint_name_of_node: Mapping[int, str], path: str = "") -> dict[str, SpringParams]:
    """{first joint name: SpringParams} from a glTF document's top-level `extensions` object;
    joint_name_of_node maps node index -> the rig's joint name. Empty for files without VRM springs."""
    if not isinstance(extensions, dict):
        return {}
    out: dict[str, SpringParams] = {}
    try:
        entries = _vrm0(extensions) + _vrm1(extensions)
    except (AttributeError, TypeError) as exc:
        warnings.warn(f"{path}: ignoring malformed VRM spring settings ({exc})", stacklevel=2)
        return {}
    for node, values in entries:
        name = joint_name_of_node.get(node) if isinstance(node, int) else None
        if name is None:
            warnings.warn(f"{path}: VRM spring settings name node {node!r}, which is not a joint; skipped", stacklevel=2)
            continue
        try:
            out[name] = _params(**values)
        except (DriveValueError, TypeError, ValueError) as exc:
            warnings.warn(f"{path}: VRM spring settings of {name} skipped ({exc})", stacklevel=2)
    return out

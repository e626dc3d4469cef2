"""A MakeHuman body shaped by macro and proportion targets, put in a clean T-pose, with its
25-joint VRoid skeleton and ground-truth skin weights, in metres (+Y up, facing +Z, feet at y=0).

The A-pose arms are straightened with linear blend skinning on MakeHuman's game_engine weights:
each upper arm, forearm and hand is turned (shortest rotation about its head, children
following) until shoulder→elbow, elbow→wrist and wrist→middle fingertip point along ±X.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.data import makehuman as mh
from drive_core.skeleton import CORE_BODY_JOINTS, MAKEHUMAN_GAME_ENGINE

DECIMETRE = 0.1
TIP_INSET = 0.05  # decimetres between the hand tip joint and the end of the middle finger
ETHNICITIES = ("african", "asian", "caucasian")
#: Anime-style proportion targets and what each `BodyShape` field scales.
HEAD_TARGETS = ("head/head-scale-vert-incr", "head/head-scale-horiz-incr", "head/head-scale-depth-incr")
LEG_TARGETS = ("legs/upperlegs-height-incr", "legs/lowerlegs-height-incr")
EYE_TARGETS = ("eyes/l-eye-scale-incr", "eyes/r-eye-scale-incr")
NECK_TARGET = "neck/measure-neck-circ-decr"
WAIST_TARGET = "torso/measure-waist-circ-decr"


@dataclass(frozen=True)
class BodyShape:
    """MakeHuman macro values in [0, 1] (gender 0 female .. 1 male; age 0.1875 = 11 years,
    0.5 = 25 years; muscle, weight, height, proportions 0.5 average) plus ethnicity (3,) mixing
    weights and the weights of the anime proportion targets (bigger head and eyes, longer legs,
    thinner neck and waist)."""

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height: float = 0.5
    proportions: float = 0.5
    ethnicity: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    head: float = 0.0
    legs: float = 0.0
    eyes: float = 0.0
    neck: float = 0.0
    waist: float = 0.0


def _split(value: float, low: str, mid: str, high: str) -> list[tuple[str, float]]:
    """Weights of the two MakeHuman categories around `value`: [0, 0.5] blends low→mid, [0.5, 1] mid→high."""
    v = float(np.clip(value, 0.0, 1.0))
    if v < 0.5:
        return [(low, 1.0 - 2.0 * v), (mid, 2.0 * v)]
    return [(mid, 2.0 - 2.0 * v), (high, 2.0 * v - 1.0)]


def _age_split(age: float) -> list[tuple[str, float]]:
    """child (11 years, 0.1875) → young (25 years, 0.5) → old (90 years, 1.0)."""
    a = float(np.clip(age, 0.1875, 1.0))
    if a < 0.5:
        t = (a - 0.1875) / (0.5 - 0.1875)
        return [("child", 1.0 - t), ("young", t)]
    t = (a - 0.5) / 0.5
    return [("young", 1.0 - t), ("old", t)]


def shape_targets(shape: BodyShape) -> list[tuple[str, float]]:
    """(target name, weight) pairs for `shape`, as MakeHuman's macro modifiers combine them."""
    genders = [("female", 1.0 - shape.gender), ("male", shape.gender)]
    ages = _age_split(shape.age)
    muscles = _split(shape.muscle, "minmuscle", "averagemuscle", "maxmuscle")
    weights = _split(shape.weight, "minweight", "averageweight", "maxweight")
    heights = [(name, w) for name, w in _split(shape.height, "minheight", "", "maxheight") if name]
    props = [(name, w) for name, w in _split(shape.proportions, "uncommonproportions", "", "idealproportions") if name]
    out: list[tuple[str, float]] = []
    for g, wg in genders:
        for a, wa in ages:
            for e, we in zip(ETHNICITIES, shape.ethnicity):
                out.append((f"macrodetails/{e}-{g}-{a}", wg * wa * we))
            for m, wm in muscles:
                for w, ww in weights:
                    base = wg * wa * wm * ww
                    out.append((f"macrodetails/universal-{g}-{a}-{m}-{w}", base))
                    out += [(f"macrodetails/height/{g}-{a}-{m}-{w}-{h}", base * wh) for h, wh in heights]
                    out += [(f"macrodetails/proportions/{g}-{a}-{m}-{w}-{p}", base * wp) for p, wp in props]
    out += [(t, shape.head) for t in HEAD_TARGETS] + [(t, shape.legs) for t in LEG_TARGETS]
    out += [(t, shape.eyes) for t in EYE_TARGETS] + [(NECK_TARGET, shape.neck), (WAIST_TARGET, shape.waist)]
    return [(name, weight) for name, weight in out if weight > 1e-6]


@dataclass(frozen=True)
class Body:
    """A T-posed body in metres.

    vertices: (V, 3) float32; faces: (F, 3) int64 (body skin, then both eyeballs).
    weights: (V, 22) float32 over CORE_BODY_JOINTS, rows sum to 1.
    joints: (25, 3) float32 heads of BODY_JOINTS.
    eye_faces: (F,) bool, faces of the eyeballs.
    face_joint: (F,) int64 index into CORE_BODY_JOINTS of the joint that moves each face most.
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    eye_faces: np.ndarray
    face_joint: np.ndarray


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) shortest rotation taking direction a (3,) to direction b (3,)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _rotate_about(rotation: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) rotation (3, 3) about the point pivot (3,)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = pivot - rotation @ pivot
    return m


def _apply(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ m[:3, :3].T + m[:3, 3]


def _t_pose(joints: np.ndarray, tips: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-joint (22, 4, 4) transforms that straighten both arms along ±X, the posed joints (22, 3)
    and the posed hand tips (2, 3). tips: (2, 3) middle fingertips, left then right."""
    index = {n: i for i, n in enumerate(CORE_BODY_JOINTS)}
    transforms = np.tile(np.eye(4), (len(CORE_BODY_JOINTS), 1, 1))
    posed = joints.copy()
    posed_tips = tips.copy()
    for side, sign, tip_row in (("L", 1.0, 0), ("R", -1.0, 1)):
        chain = [index[f"J_Bip_{side}_{n}"] for n in ("UpperArm", "LowerArm", "Hand")]
        current = np.eye(4)
        for k, j in enumerate(chain):
            head = posed[j]
            end = _apply(current, joints[chain[k + 1]]) if k + 1 < len(chain) else _apply(current, tips[tip_row])
            current = _rotate_about(_rotation_between(end - head, np.array([sign, 0.0, 0.0])), head) @ current
            transforms[j] = current
            if k + 1 < len(chain):
                posed[chain[k + 1]] = _apply(current, joints[chain[k + 1]])
        posed_tips[tip_row] = _apply(current, tips[tip_row])
    return transforms, posed, posed_tips


def build_body(shape: BodyShape) -> Body:
    """The body of `shape` in the T-pose, metres, feet at y=0."""
    mesh = mh.base_mesh()
    raw = mh.apply_targets(shape_targets(shape))
    rig = mh.game_engine_rig()
    head_cube = dict(zip(rig.names, rig.head_cube))
    tail_cube = dict(zip(rig.names, rig.tail_cube))
    joints = mh.cube_centers(raw, [head_cube[MAKEHUMAN_GAME_ENGINE[n]] for n in CORE_BODY_JOINTS])
    tips = mh.cube_centers(raw, [tail_cube["middle_03_l"], tail_cube["middle_03_r"]])

    groups = mh.vertex_groups()
    keep = np.concatenate([np.arange(mh.BODY_VERTEX_COUNT)] + [groups[g] for g in mh.EYE_GROUPS])
    remap = np.full(len(raw), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    quads = [mesh.group_quads("body")] + [mesh.group_quads(g) for g in mh.EYE_GROUPS]
    quads_all = remap[np.concatenate(quads)]
    faces = np.concatenate([quads_all[:, [0, 1, 2]], quads_all[:, [0, 2, 3]]])
    eye_quads = np.arange(len(quads_all)) >= len(quads[0])
    eye_faces = np.concatenate([eye_quads, eye_quads])

    weights = mh.body_joint_weights()[keep]
    transforms, joints, tips = _t_pose(joints, tips)
    verts = raw[keep]
    blended = (weights.astype(np.float64) @ transforms[:, :3, :].reshape(len(transforms), 12)).reshape(-1, 3, 4)
    posed = np.einsum("vab,vb->va", blended[:, :, :3], verts) + blended[:, :, 3]

    body_verts = posed[: mh.BODY_VERTEX_COUNT]
    # the fingertip cube sits at the tip's surface or just past it: keep the end inside the finger
    tips[0, 0] = min(tips[0, 0], body_verts[:, 0].max() - TIP_INSET)
    tips[1, 0] = max(tips[1, 0], body_verts[:, 0].min() + TIP_INSET)
    head = joints[CORE_BODY_JOINTS.index("J_Bip_C_Head")]
    head_top = np.array([head[0], body_verts[:, 1].max(), head[2]])
    all_joints = np.concatenate([joints, head_top[None], tips])
    ground = np.array([0.0, body_verts[:, 1].min(), 0.0])
    return Body(
        vertices=((posed - ground) * DECIMETRE).astype(np.float32),
        faces=faces,
        weights=weights,
        joints=((all_joints - ground) * DECIMETRE).astype(np.float32),
        eye_faces=eye_faces,
        face_joint=weights[faces].mean(axis=1).argmax(axis=1),
    )

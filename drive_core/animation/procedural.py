"""Motions the project authors itself: walk, idle, wave, jump and spin on the 25-joint body skeleton.

    python -m drive_core.workflows.motion_assets assets/motions    # writes {walk,idle,wave,jump,spin}.bvh

Skeleton. `reference_skeleton()` is BODY_JOINTS in a T-pose, 1.62 m to the top of the head,
metres, +Y up, facing +Z, the character's left at +X, arms straight out along ±X, feet flat with
the ankles 8 cm and the toe joints 2 cm above the ground (y = 0). Like a rig (drive_core.pose)
every joint's rest orientation is the world frame, so a local rotation turns the bones below a
joint about that joint, in its parent's posed frame (the world frame at rest).

Rotation names used below (angles in radians), each a rotation about an axis of the parent's
frame (the world axes at rest):

* pitch(a): about -X. A bone pointing down swings forward (+Z); one pointing up leans back; one
  pointing forward (a foot) tilts its tip up.
* yaw(a): about +Y. The character turns to its left (+Z toward +X).
* roll(a): about +Z. A bone pointing along +X (the left arm) rises; one pointing down swings to +X.

Left-side angles are written once; the right side gets the mirror image (x -> -x), which keeps
pitch and negates yaw and roll, so "arms down" is roll(-ARMS_DOWN) on the left upper arm and
roll(+ARMS_DOWN) on the right one. Walk and idle bring the arms down from the T-pose by ARMS_DOWN
(72°) at the upper arms, with the elbows slightly bent.

Timing. A clip of `seconds` at `fps` has round(seconds · fps) + 1 frames spanning t = 0..seconds.
Periodic terms use whole cycles over that span, with phases computed from integer frame counts,
so the cycles (walk, idle, and wave and spin, which start and end in the same pose) have their
first and last frames equal (walk: up to the root's forward travel). A player that loops a
cycle should skip the repeated last frame. Everything is a smooth function of time (sums of
sines and raised-cosine windows); the walk's pelvis height is then set so that the lowest foot
joint touches the ground (a soft minimum, within SOFT_CONTACT_M · ln 4 above it), and the jump's
crouch bends the legs by two-bone IK so the feet stay flat where they are. The same arguments
give the same bytes.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.motion import Motion
from drive_core.pose import skeleton_motion
from drive_core.errors import DriveValueError
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, Skeleton

#: Rest positions (metres) of the left and centre joints; right joints mirror the left ones in x.
_REST = {
    "J_Bip_C_Hips": (0.0, 0.93, 0.0), "J_Bip_C_Spine": (0.0, 1.00, 0.0), "J_Bip_C_Chest": (0.0, 1.10, 0.0),
    "J_Bip_C_UpperChest": (0.0, 1.22, 0.0), "J_Bip_C_Neck": (0.0, 1.40, 0.0), "J_Bip_C_Head": (0.0, 1.47, 0.0),
    "J_Bip_C_HeadTop_End": (0.0, 1.62, 0.0),
    "J_Bip_L_Shoulder": (0.03, 1.36, 0.0), "J_Bip_L_UpperArm": (0.16, 1.36, 0.0),
    "J_Bip_L_LowerArm": (0.42, 1.36, 0.0), "J_Bip_L_Hand": (0.66, 1.36, 0.0),
    "J_Bip_L_HandTip_End": (0.84, 1.36, 0.0),
    "J_Bip_L_UpperLeg": (0.09, 0.91, 0.0), "J_Bip_L_LowerLeg": (0.09, 0.50, 0.0),
    "J_Bip_L_Foot": (0.09, 0.08, 0.0), "J_Bip_L_ToeBase": (0.09, 0.02, 0.12),
}
#: Upper-arm angle from the T-pose down toward the sides in walk, idle, wave and spin.
ARMS_DOWN = math.radians(72.0)
#: One walk cycle (two steps), seconds.
WALK_PERIOD = 1.1
#: Sharpness of the soft minimum that puts the walk's lowest foot joint on the ground, metres.
SOFT_CONTACT_M = 0.004
#: Gravity for the jump's flight, m/s².
GRAVITY = 9.81
_FEET = ("J_Bip_L_Foot", "J_Bip_L_ToeBase", "J_Bip_R_Foot", "J_Bip_R_ToeBase")
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def reference_skeleton() -> Skeleton:
    """The 25 BODY_JOINTS in the T-pose described in the module docstring (metres)."""
    positions = []
    for name in BODY_JOINTS:
        mirrored = name.replace("_R_", "_L_")
        x, y, z = _REST[mirrored]
        positions.append((-x if mirrored != name else x, y, z))
    return Skeleton(BODY_JOINTS, np.array(BODY_PARENTS, dtype=np.int32), np.array(positions), ("body",) * 25)


# ------------------------------------------------------------------ rotations and timing
def _about(axis, angles) -> np.ndarray:
    """(T, 4) wxyz rotations by `angles` (T,) radians about the unit `axis` (3,)."""
    half = 0.5 * np.asarray(angles, dtype=np.float64)[:, None]
    return np.concatenate([np.cos(half), np.sin(half) * np.asarray(axis, dtype=np.float64)], axis=1)


def pitch(angles) -> np.ndarray:
    """(T, 4) rotations about -X (see the module docstring)."""
    return _about((-1.0, 0.0, 0.0), angles)


def yaw(angles) -> np.ndarray:
    """(T, 4) rotations about +Y."""
    return _about((0.0, 1.0, 0.0), angles)


def roll(angles) -> np.ndarray:
    """(T, 4) rotations about +Z."""
    return _about((0.0, 0.0, 1.0), angles)


def _elbow(angles) -> np.ndarray:
    """(T, 4) rotations about -Y: a left forearm (along +X at rest) swings forward."""
    return _about((0.0, -1.0, 0.0), angles)


def _mul(*quats: np.ndarray) -> np.ndarray:
    """Hamilton product q1 · q2 · ... of (T, 4) wxyz quaternions (the rightmost acts first)."""
    out = quats[0]
    for q in quats[1:]:
        w1, x1, y1, z1 = np.moveaxis(out, -1, 0)
        w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
        out = np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)
    return out


def _mirror(q: np.ndarray) -> np.ndarray:
    """The rotation (T, 4) seen in the mirror x -> -x (left <-> right): (w, x, -y, -z)."""
    return q * np.array([1.0, 1.0, -1.0, -1.0])


def _frame_count(fps: float, seconds: float) -> int:
    fps, seconds = float(fps), float(seconds)
    if not (math.isfinite(fps) and fps > 0 and math.isfinite(seconds) and seconds > 0):
        raise DriveValueError(f"fps and seconds must be positive and finite, got {fps} and {seconds}")
    count = round(seconds * fps) + 1
    if count < 3:
        raise DriveValueError(f"{seconds} s at {fps} fps gives {count} frames; a clip needs at least 3")
    return count


def _phase(count: int, cycles: int) -> np.ndarray:
    """(T,) phase 2π · cycles · i / (T - 1), wrapped into [0, 2π) through integer arithmetic so that
    the first and last frames get exactly the same phase."""
    return 2.0 * np.pi * ((np.arange(count) * cycles) % (count - 1)) / (count - 1)


def _bump(phase: np.ndarray, power: int) -> np.ndarray:
    """(T,) smooth periodic bump ((1 + cos phase) / 2)^power: 1 at phase 0, 0 at ±π."""
    return (0.5 * (1.0 + np.cos(phase))) ** power


def _window(t: np.ndarray, start: float, stop: float) -> np.ndarray:
    """(T,) sin² rise and fall over [start, stop] (peak 1 at the middle), 0 outside; C¹."""
    u = np.clip((t - start) / (stop - start), 0.0, 1.0)
    return np.sin(np.pi * u) ** 2


def _motion(skeleton: Skeleton, fps: float, count: int, joints: dict[str, np.ndarray],
            root: np.ndarray | None = None) -> Motion:
    """A Motion over `skeleton` with the given local rotations (name -> (T, 4); identity
    elsewhere) and root positions (T, 3) (default: the rest position)."""
    rotations = np.tile(_IDENTITY, (count, len(skeleton), 1))
    for name, q in joints.items():
        rotations[:, skeleton.index(name)] = q
    if root is None:
        root = np.repeat(skeleton.positions[:1].astype(np.float64), count, axis=0)
    return skeleton_motion(skeleton, rotations, root, fps)


def _sides(joints: dict[str, np.ndarray], bone: str, left: np.ndarray, right: np.ndarray) -> None:
    """Set J_Bip_L_<bone> to `left` and J_Bip_R_<bone> to the mirror of `right` (written as a left-side rotation)."""
    joints[f"J_Bip_L_{bone}"] = left
    joints[f"J_Bip_R_{bone}"] = _mirror(right)


def _arm(down: np.ndarray, swing: np.ndarray, bend: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left upper-arm and forearm rotations (T, 4): lowered by `down` from the T-pose, then swung
    forward by `swing`; elbow bent forward by `bend`."""
    return _mul(pitch(swing), roll(-down)), _elbow(bend)


# ------------------------------------------------------------------ the motions
def walk_cycle(fps: float = 30, seconds: float = WALK_PERIOD) -> Motion:
    """Walking forward along +Z at about 1.2 m/s, round(seconds / WALK_PERIOD) cycles (at least one).

    Per leg, with phase φ (right leg: φ + π): hip flexion 5° + 18° sin φ (the heel strikes at
    φ = π/2), knee flexion peaking at about 60° early in the swing, ankle keeping the foot flat
    with the toe up at heel strike and down at push-off. Arms swing ±15° against the legs, the
    pelvis turns ±5° and tilts ±3° with the chest turning back, the root shifts ±2 cm toward the
    stance foot, and its height follows the legs (two bobs per cycle). Speed: the feet travel, in
    the pelvis frame, twice the ankles' fore-aft range per cycle."""
    skeleton = reference_skeleton()
    count = _frame_count(fps, seconds)
    span = (count - 1) / fps
    cycles = max(1, round(span / WALK_PERIOD))
    phase = _phase(count, cycles)
    joints: dict[str, np.ndarray] = {}
    limbs = {}
    for side, p in (("L", phase), ("R", phase + np.pi)):
        hip = math.radians(5.0) + math.radians(18.0) * np.sin(p)
        knee = (math.radians(5.0) + math.radians(55.0) * _bump(p + 0.35, 4)
                + math.radians(10.0) * _bump(p - 2.1, 6))
        foot = math.radians(8.0) * _bump(p - 0.5 * np.pi, 6) - math.radians(25.0) * _bump(p + 0.5 * np.pi - 0.2, 8)
        arm = _arm(np.full(count, ARMS_DOWN), math.radians(3.0) - math.radians(15.0) * np.sin(p),
                   math.radians(18.0) - math.radians(8.0) * np.sin(p))
        limbs[side] = (pitch(hip), pitch(-knee), pitch(knee - hip + foot), *arm)  # the foot's pitch is `foot`
    for k, bone in enumerate(("UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm")):
        _sides(joints, bone, limbs["L"][k], limbs["R"][k])
    sway = np.sin(phase)
    tilt = -np.cos(phase)
    joints["J_Bip_C_Hips"] = _mul(yaw(-math.radians(5.0) * sway), roll(math.radians(3.0) * tilt))
    joints["J_Bip_C_Spine"] = _mul(yaw(math.radians(3.0) * sway), roll(-math.radians(3.0) * tilt),
                                   pitch(np.full(count, -math.radians(3.0))))
    joints["J_Bip_C_Chest"] = yaw(math.radians(3.0) * sway)
    joints["J_Bip_C_Neck"] = yaw(-math.radians(1.0) * sway)

    rest = skeleton.positions.astype(np.float64)
    fixed = _motion(skeleton, fps, count, joints, np.zeros((count, 3)))
    pos = fixed.global_positions().astype(np.float64)
    ankles = [skeleton.index(f"J_Bip_{s}_Foot") for s in "LR"]
    speed = 2.0 * np.ptp(pos[:, ankles, 2], axis=0).mean() * cycles / span
    feet = [skeleton.index(name) for name in _FEET]
    lift = pos[:, feet, 1] - rest[feet, 1]  # height of each foot joint above its rest height, root at 0
    contact = -SOFT_CONTACT_M * np.log(np.exp(-lift / SOFT_CONTACT_M).sum(axis=1))  # <= min(lift)
    t = np.arange(count) / fps
    root = np.stack([-0.02 * np.cos(phase), -contact, speed * t], axis=1)
    return _motion(skeleton, fps, count, joints, root)


def _idle_body(count: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Standing at rest, breathing and shifting weight, once over the clip: the rotations and root (T, 3)."""
    skeleton = reference_skeleton()
    once, twice = _phase(count, 1), _phase(count, 2)
    shift = 0.015 * np.sin(once)  # root sideways toward +X and back, metres
    leg_length = float(skeleton.positions[skeleton.index("J_Bip_L_UpperLeg"), 1]
                       - skeleton.positions[skeleton.index("J_Bip_L_Foot"), 1])
    lean = np.arcsin(shift / leg_length)  # legs lean back under the moved hips: feet stay put
    joints = {"J_Bip_L_UpperLeg": roll(-lean), "J_Bip_R_UpperLeg": roll(-lean),  # the same world roll
              "J_Bip_L_Foot": roll(lean), "J_Bip_R_Foot": roll(lean)}
    breath = np.sin(twice)
    upper, fore = _arm(np.full(count, ARMS_DOWN), math.radians(2.0) * breath, np.full(count, math.radians(10.0)))
    _sides(joints, "UpperArm", upper, upper)
    _sides(joints, "LowerArm", fore, fore)
    joints["J_Bip_C_Spine"] = roll(math.radians(2.0) * np.sin(once))
    joints["J_Bip_C_UpperChest"] = pitch(math.radians(1.5) * breath)
    joints["J_Bip_C_Head"] = _mul(yaw(math.radians(4.0) * np.sin(once + 1.0)),
                                  pitch(math.radians(2.0) * np.sin(3 * once)))
    root = np.repeat(skeleton.positions[:1].astype(np.float64), count, axis=0)
    root[:, 0] += shift
    return joints, root


def idle_sway(fps: float = 30, seconds: float = 6.0) -> Motion:
    """Standing with the arms down: a weight shift of ±1.5 cm sideways over the clip (the legs lean
    so the feet stay put, the spine leans the other way), two breaths (chest and arms), a slow look around."""
    count = _frame_count(fps, seconds)
    joints, root = _idle_body(count)
    return _motion(reference_skeleton(), fps, count, joints, root)


def wave(fps: float = 30, seconds: float = 3.0) -> Motion:
    """Standing as in `idle_sway`, the right arm rises over 0.7 s until the hand is above the head,
    the forearm waves ±25° side to side at 2 Hz, and the arm comes down over the last 0.7 s."""
    count = _frame_count(fps, seconds)
    joints, root = _idle_body(count)
    t = np.arange(count) / fps
    span = (count - 1) / fps
    ramp = min(0.7, span / 3)
    up = np.clip(np.minimum(t, span - t) / ramp, 0.0, 1.0)
    up = up * up * (3.0 - 2.0 * up)  # smoothstep: 0 at the ends, 1 while waving
    raise_to = math.radians(60.0)
    arm = roll(-ARMS_DOWN + (ARMS_DOWN + raise_to) * up)
    fore = _mul(roll(up * (math.radians(30.0) + math.radians(25.0) * np.sin(2 * np.pi * 2.0 * t))),
                _elbow((1.0 - up) * math.radians(10.0)))
    joints["J_Bip_R_UpperArm"] = _mirror(arm)
    joints["J_Bip_R_LowerArm"] = _mirror(fore)
    return _motion(reference_skeleton(), fps, count, joints, root)


def _crouch_legs(drop: np.ndarray, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip, knee and ankle flexion (T,) radians that lower the hips by `drop` (T,) metres with the
    ankle kept straight below the hip and the foot flat (planar two-bone IK)."""
    pos = skeleton.positions.astype(np.float64)
    hip, knee, ankle = (pos[skeleton.index(f"J_Bip_L_{b}")] for b in ("UpperLeg", "LowerLeg", "Foot"))
    thigh, shin = np.linalg.norm(knee - hip), np.linalg.norm(ankle - knee)
    reach = np.clip(thigh + shin - drop, abs(thigh - shin), thigh + shin)
    bend = np.pi - np.arccos(np.clip((thigh**2 + shin**2 - reach**2) / (2 * thigh * shin), -1.0, 1.0))
    flex = np.arccos(np.clip((thigh**2 + reach**2 - shin**2) / (2 * thigh * reach), -1.0, 1.0))
    return flex, bend, bend - flex


def _jump_drop(t: np.ndarray, takeoff: float, landing: float, span: float, speed: float) -> np.ndarray:
    """(T,) how far the hips are below standing in `jump`, metres. Before `takeoff` the cubic
    speed · Δ · u²(1 - u) (u = t / takeoff, Δ = takeoff) sinks from rest and rises to leave the
    ground at `speed` m/s; after `landing` the mirror-image cubic speed · Δ · u(1 - u)² meets the
    ground at `speed` and settles back to rest with zero velocity at `span`. Each is 4/27 · speed · Δ
    deep at its lowest."""
    before = np.clip(t / takeoff, 0.0, 1.0)
    after = np.clip((t - landing) / (span - landing), 0.0, 1.0)
    return speed * (takeoff * before**2 * (1.0 - before) + (span - landing) * after * (1.0 - after) ** 2)


def jump(fps: float = 30, seconds: float = 1.6) -> Motion:
    """A standing jump in place, timed as fractions of the clip: crouch and push off over the first
    37.5% with the arms swinging back, fly for a quarter of the clip on a ballistic arc (apex at
    the middle, legs tucked, arms forward), land and settle over the rest. The hips' height is
    continuous in velocity (`_jump_drop`); at 1.6 s the crouches are 17 cm deep and the apex is
    20 cm up. The legs bend by IK so the feet stay flat on the ground until take-off. The first
    and last frames are the standing pose with the arms down."""
    skeleton = reference_skeleton()
    count = _frame_count(fps, seconds)
    span = (count - 1) / fps
    t = np.arange(count) / fps
    takeoff, landing = 0.375 * span, 0.625 * span
    flight_time = landing - takeoff
    tau = np.clip(t - takeoff, 0.0, flight_time)
    height = 0.5 * GRAVITY * tau * (flight_time - tau)
    drop = _jump_drop(t, takeoff, landing, span, 0.5 * GRAVITY * flight_time)
    flex, bend, ankle = _crouch_legs(drop, skeleton)
    tuck = math.radians(35.0) * _window(t, takeoff, landing)
    joints: dict[str, np.ndarray] = {}
    for bone, angle in (("UpperLeg", flex + tuck), ("LowerLeg", -(bend + 2.0 * tuck)), ("Foot", ankle + tuck)):
        q = pitch(angle)
        _sides(joints, bone, q, q)
    swing = math.radians(-35.0) * _window(t, 0.0, takeoff) + math.radians(50.0) * _window(t, 0.6 * takeoff, landing)
    upper, fore = _arm(ARMS_DOWN * (1.0 - 0.3 * _window(t, takeoff, landing)), swing,
                       math.radians(15.0) * (1.0 - np.cos(2 * np.pi * t / span)) / 2.0)
    _sides(joints, "UpperArm", upper, upper)
    _sides(joints, "LowerArm", fore, fore)
    joints["J_Bip_C_Spine"] = pitch(-math.radians(30.0) * drop / drop.max())  # lean forward as the hips sink
    root = np.repeat(skeleton.positions[:1].astype(np.float64), count, axis=0)
    root[:, 1] += height - drop
    return _motion(skeleton, fps, count, joints, root)


def spin(fps: float = 30, seconds: float = 2.0) -> Motion:
    """One full turn to the left (+360° about +Y) in place, easing in and out (the yaw's rate is
    1 - cos 2πu over the clip's progress u), the arms lifting 20° away from the sides mid-turn."""
    count = _frame_count(fps, seconds)
    u = np.arange(count) / (count - 1)
    turn = 2.0 * np.pi * u - np.sin(2.0 * np.pi * u)
    lift = 0.5 * (1.0 - np.cos(_phase(count, 1)))
    upper, fore = _arm(ARMS_DOWN - math.radians(20.0) * lift, np.zeros(count), np.full(count, math.radians(10.0)))
    joints = {"J_Bip_C_Hips": yaw(turn)}
    _sides(joints, "UpperArm", upper, upper)
    _sides(joints, "LowerArm", fore, fore)
    return _motion(reference_skeleton(), fps, count, joints)


#: File stem -> the function that makes the clip (with its default arguments).
MOTIONS = {"walk": walk_cycle, "idle": idle_sway, "wave": wave, "jump": jump, "spin": spin}

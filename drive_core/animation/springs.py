"""Spring bones for a rig's secondary chains (hair, cloth, accessories): the VRM SpringBone scheme.

Every joint outside group "body" is simulated. Its bone runs to its first simulated child, or,
for the last joint of a chain, to a virtual tail continuing its incoming bone with that bone's
length (VRM 0's 7 cm, straight down, when the incoming bone is shorter than 1 mm). Per joint and time step h,
with the tail's current and previous world positions (the VRM SpringBone update):

    next = cur + (cur - prev) · keep + (stiffness · rest_dir + gravity_power · gravity_dir) · h² / H_REF
    next = head + normalize(next - head) · length; push out of colliders; re-normalise
    local rotation = from_to(rest bone direction, direction of next in the parent's frame)

rest_dir is the rest bone direction carried by the parent's current rotation (rig joints have
identity rest orientations). VRM applies `dt · stiffness` per frame; here the same parameters are
read at the reference step H_REF = 1/60 s and scaled to any step (`h² / H_REF`, and drag as
`keep = (1 - drag) ^ (h / H_REF)`), so the settled state does not depend on the step and the
motion hardly does. The step is fixed (`substeps` per frame, by default ceil(SIM_HZ / fps): a
1/240 s step at 24, 30, 60 and 120 fps, so a clip moves the same at all of them), and the body pose between
two frames is interpolated (rotations nlerp, positions lerp), so colliders sweep instead of
jumping. Collision: `distance to the collider - radius - hit_radius < 0` pushes the tail out
along the normal (the deepest collider first, COLLISION_PASSES times). Where a joint's rest
tail lies within radius + hit_radius of a collider, that joint keeps only its rest distance from
it (or ignores it when that is below REST_SHRINK of the radius: a long hair tip resting on the
thigh), so the rest pose is a resting state and one joint never shrinks a collider for others.
The springs start at the first pose with the tails at their rest directions, pushed out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from drive_core.animation.colliders import Capsule, body_colliders, segment_distance
from drive_core.motion import Motion
from drive_core.errors import DriveValueError
from drive_core.rotation import matrix_to_quat, normalize_quats, quat_to_matrix
from drive_core.skeleton import Skeleton
from drive_core.spring_params import SpringParams, default_params

#: The step at which the VRM parameters are read, seconds.
H_REF = 1.0 / 60.0
#: Default simulation rate: substeps per frame = ceil(SIM_HZ / fps).
SIM_HZ = 240.0
#: Virtual tail length when the last joint has no usable incoming bone, metres (VRM 0).
VIRTUAL_TAIL_M = 0.07
#: Bones shorter than this are not used for directions, metres.
MIN_BONE_M = 1e-3
#: Push-out passes per joint and step.
COLLISION_PASSES = 3
#: A tail resting inside a collider keeps this much less than its rest distance from the axis...
REST_CLEARANCE_M = 1e-4
#: ...unless that is below this fraction of the radius: then the joint ignores the collider.
REST_SHRINK = 0.5


@dataclass(frozen=True)
class SpringChain:
    """parent: the joint the chain hangs off (a body joint, or a simulated joint for a branch).
    joints: the chain's joint indices, root to tip. group: the first joint's group."""

    parent: int
    joints: tuple[int, ...]
    group: str


def find_chains(skeleton: Skeleton) -> list[SpringChain]:
    """The runs of non-body joints, root to tip, following each joint's first non-body child;
    further children start chains of their own. Chains come in skeleton order of their roots."""
    sim = ~skeleton.group_mask("body")
    first = _first_sim_child(skeleton, sim)
    chains = []
    for j in np.flatnonzero(sim):
        p = int(skeleton.parents[j])
        if p >= 0 and sim[p] and first[p] == j:
            continue
        run = [int(j)]
        while first[run[-1]] >= 0:
            run.append(int(first[run[-1]]))
        chains.append(SpringChain(p, tuple(run), skeleton.groups[j]))
    return chains


@dataclass(frozen=True, eq=False)
class SpringState:
    """After a step, per simulated joint (S of them, in skeleton order, see `SpringRig.joints`):
    tails (S, 3) float32 world tail positions; velocities (S, 3) float32 tail velocities over
    the step, m/s; rotations (S, 4) float32 wxyz local rotations."""

    tails: np.ndarray
    velocities: np.ndarray
    rotations: np.ndarray


class SpringRig:
    """The spring bones of a rig and their state. Drive it with body poses: `reset(rot, pos)`
    then `step(rot, pos, h)` per time step, where rot (J, 3, 3) and pos (J, 3) are the world
    rotations and positions of the rig's joints (entries of simulated joints are ignored).

    params: per-chain overrides, keyed by a chain's first joint name or by a group name (the
    chain's name wins); others use `default_params(group)`. colliders: default `body_colliders`.
    """

    def __init__(self, skeleton: Skeleton, params: Mapping[str, SpringParams] | None = None,
                 colliders: tuple[Capsule, ...] | None = None):
        params = dict(params or {})
        unknown = set(params) - set(skeleton.names) - {"hair", "cloth", "accessory"}
        if unknown:
            raise DriveValueError(f"spring params for unknown chains or groups: {', '.join(sorted(unknown))}")
        self.skeleton = skeleton
        sim = ~skeleton.group_mask("body")
        #: (S,) int64 simulated joint indices, skeleton order.
        self.joints = np.flatnonzero(sim)
        if len(self.joints) and (skeleton.parents[self.joints] < 0).any():
            raise DriveValueError("a secondary joint has no parent to hang from")
        #: The chains (`find_chains`), for reference.
        self.chains = find_chains(skeleton)
        slot = np.full(len(skeleton), -1)
        slot[self.joints] = np.arange(len(self.joints))
        rest = skeleton.positions.astype(np.float64)
        first = _first_sim_child(skeleton, sim)
        tails = np.empty((len(self.joints), 3))
        for s, j in enumerate(self.joints):
            if first[j] >= 0:
                tails[s] = rest[first[j]]
            else:
                incoming = rest[j] - rest[skeleton.parents[j]]
                length = np.linalg.norm(incoming)
                tails[s] = rest[j] + (incoming if length >= MIN_BONE_M else np.array([0.0, -VIRTUAL_TAIL_M, 0.0]))
        #: (S, 3) float64 rest positions of the simulated joints' tails.
        self.rest_tails = tails
        bone = tails - rest[self.joints]
        self._length = np.linalg.norm(bone, axis=1)
        if (self._length < MIN_BONE_M).any():
            bad = skeleton.names[self.joints[np.argmin(self._length)]]
            raise DriveValueError(f"secondary joint {bad} has a zero-length bone to its child")
        self._axis = bone / self._length[:, None]
        self._offset = rest[self.joints] - rest[skeleton.parents[self.joints]]
        chosen = [default_params(skeleton.groups[j]) for j in self.joints]
        for chain in self.chains:
            p = params.get(skeleton.names[chain.joints[0]], params.get(chain.group))
            for j in chain.joints:
                if p is not None:
                    chosen[slot[j]] = p
        self._stiff = np.array([p.stiffness for p in chosen])
        self._drag = np.array([p.drag for p in chosen])
        self._gravity = np.array([np.multiply(p.gravity_dir, p.gravity_power) for p in chosen]).reshape(-1, 3)
        self._hit = np.array([p.hit_radius for p in chosen])
        depth = np.zeros(len(self.joints), dtype=np.int64)
        for s, j in enumerate(self.joints):
            p = skeleton.parents[j]
            depth[s] = depth[slot[p]] + 1 if sim[p] else 0
        self._levels = [np.flatnonzero(depth == d) for d in range(int(depth.max(initial=-1)) + 1)]
        self.colliders = body_colliders(skeleton) if colliders is None else tuple(colliders)
        #: (S, C) float64 distance each tail keeps from each collider's axis (0: ignored).
        self.reach = self._rest_reach(tails)
        self._tails = np.zeros((len(self.joints), 3))
        self._prev = np.zeros((len(self.joints), 3))

    def posed_tails(self, motion: Motion) -> np.ndarray:
        """(T, S, 3) float32 world tail positions of the simulated joints in every frame of a
        Motion over the rig's joints (e.g. `simulate`'s result)."""
        world = motion.global_transforms()[:, self.joints].astype(np.float64)
        bones = self.rest_tails - self.skeleton.positions[self.joints]
        return (np.einsum("tnij,nj->tni", world[..., :3, :3], bones) + world[..., :3, 3]).astype(np.float32)

    def _rest_reach(self, tails: np.ndarray) -> np.ndarray:
        """(S, C) float64 collision distance of each joint's tail from each collider's axis:
        radius + hit radius, lowered to clear the rest tail (S, 3), or 0 (ignored) where that
        would take it below REST_SHRINK of the radius."""
        rest = self.skeleton.positions.astype(np.float64)
        reach = np.zeros((len(tails), len(self.colliders)))
        for c, col in enumerate(self.colliders):
            dist, _ = segment_distance(tails, col.start + rest[col.joint], col.end + rest[col.joint])
            reach[:, c] = np.minimum(col.radius + self._hit, dist - REST_CLEARANCE_M)
        return np.where(reach >= REST_SHRINK * np.array([c.radius for c in self.colliders]), reach, 0.0)

    def reset(self, rot: np.ndarray, pos: np.ndarray) -> SpringState:
        """Settle at a pose: every tail at its rest direction under the parents' rotations,
        pushed out of the colliders, at rest (zero velocity)."""
        return self._advance(rot, pos, None)

    def step(self, rot: np.ndarray, pos: np.ndarray, h: float) -> SpringState:
        """Advance every tail by one step of h seconds with the body at this pose."""
        if not h > 0:
            raise DriveValueError(f"the time step must be positive, got {h}")
        return self._advance(rot, pos, float(h))

    def _advance(self, rot: np.ndarray, pos: np.ndarray, h: float | None) -> SpringState:
        """One step of h seconds, or a reset (h None: tails placed at their rest directions)."""
        j = len(self.skeleton)
        rot, pos = np.array(rot, dtype=np.float64), np.array(pos, dtype=np.float64)
        if rot.shape != (j, 3, 3) or pos.shape != (j, 3):
            raise DriveValueError(f"a pose needs rot ({j}, 3, 3) and pos ({j}, 3), got {rot.shape}, {pos.shape}")
        starts = np.array([rot[c.joint] @ c.start + pos[c.joint] for c in self.colliders]).reshape(-1, 3)
        ends = np.array([rot[c.joint] @ c.end + pos[c.joint] for c in self.colliders]).reshape(-1, 3)
        local = np.empty((len(self.joints), 3, 3))
        for level in self._levels:
            joints = self.joints[level]
            parent_rot = rot[self.skeleton.parents[joints]]
            head = pos[self.skeleton.parents[joints]] + np.einsum("nij,nj->ni", parent_rot, self._offset[level])
            rest_dir = np.einsum("nij,nj->ni", parent_rot, self._axis[level])
            if h is None:
                nxt = self._collide(level, head, head + rest_dir * self._length[level, None], rest_dir, starts, ends)
                self._prev[level] = nxt
            else:
                cur, prev = self._tails[level], self._prev[level]
                keep = (1.0 - self._drag[level, None]) ** (h / H_REF)
                pull = self._stiff[level, None] * rest_dir + self._gravity[level]
                moved = cur + (cur - prev) * keep + pull * (h * h / H_REF)
                nxt = _on_sphere(head, moved, self._length[level], rest_dir)
                nxt = self._collide(level, head, nxt, rest_dir, starts, ends)
                self._prev[level] = cur
            self._tails[level] = nxt
            bone_dir = np.einsum("nji,nj->ni", parent_rot, nxt - head) / self._length[level, None]
            local[level] = _from_to(self._axis[level], bone_dir)
            rot[joints], pos[joints] = parent_rot @ local[level], head
        velocities = np.zeros_like(self._tails) if h is None else (self._tails - self._prev) / h
        return SpringState(self._tails.astype(np.float32), velocities.astype(np.float32),
                           matrix_to_quat(local).astype(np.float32))

    def _collide(self, level: np.ndarray, head: np.ndarray, tail: np.ndarray, fallback: np.ndarray,
                 starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Tails (n, 3) of the joints `level` pushed out of the colliders, whose axes run from
        starts (C, 3) to ends (C, 3), deepest first, and kept at bone length from head (n, 3)."""
        if not len(starts):
            return tail
        reach = self.reach[level]  # (n, C)
        for _ in range(COLLISION_PASSES):
            dist, t = segment_distance(tail[:, None], starts[None], ends[None])  # (n, C)
            closest = starts[None] + t[..., None] * (ends - starts)[None]  # (n, C, 3)
            depth = np.where(reach > 0, reach - dist, 0.0)
            worst = np.argmax(depth, axis=1)
            rows = np.flatnonzero(depth[np.arange(len(tail)), worst] > 0)
            if not len(rows):
                break
            c = worst[rows]
            away = tail[rows] - closest[rows, c]
            norm = np.linalg.norm(away, axis=1, keepdims=True)
            away = np.where(norm > 1e-9, away / np.maximum(norm, 1e-9), fallback[rows])
            tail = tail.copy()
            tail[rows] = closest[rows, c] + away * reach[rows, c, None]
            tail[rows] = _on_sphere(head[rows], tail[rows], self._length[level][rows], fallback[rows])
        return tail


def simulate(motion: Motion, skeleton: Skeleton, params: Mapping[str, SpringParams] | None = None,
             substeps: int | None = None, colliders: tuple[Capsule, ...] | None = None) -> Motion:
    """`motion` (over the rig's joints, e.g. `retarget(...).motion`) with the secondary joints'
    local rotations replaced by the spring simulation (their input rotations and translations are
    not used; they hang at their rest offsets); everything else is kept. The springs start settled
    at frame 0 (identity rotations unless a collider pushes a tail out of the first pose).
    substeps: fixed steps per frame (default ceil(SIM_HZ / fps)); params, colliders: as for
    `SpringRig`."""
    if motion.joint_names != skeleton.names:
        raise DriveValueError("the motion's joints are not the rig's joints (retarget it first)")
    steps = int(math.ceil(SIM_HZ / motion.fps - 1e-9)) if substeps is None else int(substeps)
    if steps < 1:
        raise DriveValueError(f"substeps must be at least 1, got {substeps}")
    rig = SpringRig(skeleton, params, colliders)
    world = motion.global_transforms().astype(np.float64)
    quats = matrix_to_quat(world[..., :3, :3])
    rotations = motion.rotations.astype(np.float64).copy()
    rotations[0, rig.joints] = rig.reset(world[0, :, :3, :3], world[0, :, :3, 3]).rotations
    h = 1.0 / (motion.fps * steps)
    for t in range(1, motion.frame_count):
        for k in range(1, steps + 1):
            w = k / steps
            q0, q1 = quats[t - 1], quats[t]
            q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
            rot = quat_to_matrix(normalize_quats((1 - w) * q0 + w * q1))
            pos = (1 - w) * world[t - 1, :, :3, 3] + w * world[t, :, :3, 3]
            state = rig.step(rot, pos, h)
        rotations[t, rig.joints] = state.rotations
    return Motion(motion.joint_names, motion.parents, motion.offsets, rotations, motion.root_translation, motion.fps,
                  motion.end_sites, motion.joint_translations, motion.source_scale)


def _first_sim_child(skeleton: Skeleton, sim: np.ndarray) -> np.ndarray:
    """(J,) int64: each joint's first simulated child, -1 if none."""
    first = np.full(len(skeleton), -1, dtype=np.int64)
    for j in range(len(skeleton) - 1, 0, -1):
        if sim[j]:
            first[skeleton.parents[j]] = j
    return first


def _on_sphere(head: np.ndarray, tail: np.ndarray, length: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Tails (n, 3) moved along the ray from head (n, 3) to lie at `length` (n,) from it; a tail
    on the head goes along fallback (n, 3) (unit)."""
    d = tail - head
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    unit = np.where(norm > 1e-12, d / np.maximum(norm, 1e-12), fallback)
    return head + unit * length[:, None]


def _from_to(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3, 3) shortest rotations taking unit vectors u (n, 3) to v (n, 3) (v renormalised);
    opposite vectors turn by π about an axis perpendicular to u."""
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    q = np.concatenate([1.0 + np.sum(u * v, axis=1, keepdims=True), np.cross(u, v)], axis=1)
    flip = q[:, 0] < 1e-9
    if flip.any():
        other = np.where(np.abs(u[flip, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        q[flip] = np.concatenate([np.zeros((int(flip.sum()), 1)), np.cross(u[flip], other)], axis=1)
    return quat_to_matrix(q)

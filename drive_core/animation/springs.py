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

Two ways to run the same scheme. `SpringRig.step` is the reference: one step, level by level
(a joint's head is its parent's new tail, so the levels of a chain are sequential).
`SpringRig.run` advances many steps at once as a wavefront: in its iteration i, level d takes
step i - d, so every level moves in the same few array operations and a step costs about as much
as one level of `step` (a chain of L levels needs L - 1 extra iterations per call). It reads the
body poses of all its steps at once (interpolated in bulk by `simulate_chunks`) and gives the
same result as `step` to rounding (tests/test_springs.py checks it against `simulate_stepwise`,
the reference loop; bench/springs.py times both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator, Mapping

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
#: Frames per chunk of `simulate_chunks` after the first (frame 0 alone), by default and in
#: `simulate` (where a chunk's L - 1 extra wavefront iterations hardly count, and a chunk's
#: per-step buffers stay a few MB).
CHUNK_FRAMES = 24
SIMULATE_CHUNK_FRAMES = 240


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
        #: (S, C) float64 squared reach, -1 where ignored (never hit), and the reach, -inf there.
        self._reach2 = np.where(self.reach > 0, self.reach ** 2, -1.0)
        self._reach_hit = np.where(self.reach > 0, self.reach, -np.inf)
        self._tails = np.zeros((len(self.joints), 3))
        self._prev = np.zeros((len(self.joints), 3))
        self._wavefront_layout(depth)

    def _wavefront_layout(self, depth: np.ndarray) -> None:
        """What `run` needs: the simulated joints level by level, where each one's parent is in
        its buffers, and the body joints whose poses drive the springs (`drivers`)."""
        sim_parents = self.skeleton.parents[self.joints]
        order = np.argsort(depth, kind="stable")  # (S,) slots, level by level
        place = np.empty(len(order), dtype=np.int64)
        place[order] = np.arange(len(order))
        roots = int((depth == 0).sum())
        slot = np.full(len(self.skeleton), -1)
        slot[self.joints] = np.arange(len(self.joints))
        parent_slot = slot[sim_parents[order]]
        #: (D,) int64 the body joints `run` reads poses of: the chains' body parents and the colliders' joints.
        self.drivers = np.unique(np.concatenate([sim_parents[depth == 0], [c.joint for c in self.colliders]])
                                 .astype(np.int64))
        driver = {int(j): d for d, j in enumerate(self.drivers)}
        self._order, self._place, self._roots = order, place, roots
        self._sorted_depth = depth[order]
        self._level_start = np.searchsorted(self._sorted_depth, np.arange(len(self._levels) + 1))
        # parent of each joint (in level order) in run's buffers: the root joints' body parents come
        # first (one row each), then the simulated joints in level order
        self._parent_row = np.where(parent_slot >= 0, roots + place[np.maximum(parent_slot, 0)], np.arange(len(order)))
        self._root_driver = np.array([driver[int(p)] for p in sim_parents[order[:roots]]], dtype=np.int64)
        # how far each tail can be from its chain's body parent: offsets and bones down the chain
        root_of, head_span = np.arange(len(order)), np.linalg.norm(self._offset[order], axis=1)
        for q in range(roots, len(order)):
            root_of[q] = root_of[self._parent_row[q] - roots]
            head_span[q] += head_span[self._parent_row[q] - roots]
        self._root_of = root_of
        #: (S,) float64 in level order: the largest distance of a tail from its chain's body parent.
        self._span = head_span + self._length[order]
        self._collider_driver = np.array([driver[c.joint] for c in self.colliders], dtype=np.int64)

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
        axes = _capsule_axes(starts.T[None], ends.T[None])
        local = np.empty((len(self.joints), 3, 3))
        for level in self._levels:
            joints = self.joints[level]
            parent_rot = rot[self.skeleton.parents[joints]]
            head = pos[self.skeleton.parents[joints]] + np.einsum("nij,nj->ni", parent_rot, self._offset[level])
            rest_dir = np.einsum("nij,nj->ni", parent_rot, self._axis[level])
            if h is None:
                nxt = self._collide(level, head, head + rest_dir * self._length[level, None], rest_dir, *axes)
                self._prev[level] = nxt
            else:
                cur, prev = self._tails[level], self._prev[level]
                keep = (1.0 - self._drag[level, None]) ** (h / H_REF)
                pull = self._stiff[level, None] * rest_dir + self._gravity[level]
                moved = cur + (cur - prev) * keep + pull * (h * h / H_REF)
                nxt = _on_sphere(head, moved, self._length[level], rest_dir)
                nxt = self._collide(level, head, nxt, rest_dir, *axes)
                self._prev[level] = cur
            self._tails[level] = nxt
            bone_dir = np.einsum("nji,nj->ni", parent_rot, nxt - head) / self._length[level, None]
            local[level] = _from_to(self._axis[level], bone_dir)
            rot[joints], pos[joints] = parent_rot @ local[level], head
        velocities = np.zeros_like(self._tails) if h is None else (self._tails - self._prev) / h
        return SpringState(self._tails.astype(np.float32), velocities.astype(np.float32),
                           matrix_to_quat(local).astype(np.float32))

    def _collide(self, rows, head: np.ndarray, tail: np.ndarray, fallback: np.ndarray,
                 a: np.ndarray, ab: np.ndarray, inv: np.ndarray) -> np.ndarray:
        """Tails (n, 3) of the joints `rows` (an index or slice of the S simulated joints) pushed
        out of the colliders and kept at bone length from head (n, 3). Each tail's colliders are
        the axes from a (n or 1, 3, C) along ab (n or 1, 3, C), inv (n or 1, C) = 1 / |ab|²: the
        deepest first, COLLISION_PASSES times (a pass looks again only at the tails the last one
        moved: the others are where they were)."""
        if not len(self.colliders):
            return tail
        x, r, r2, ln = tail, self._reach_hit[rows], self._reach2[rows], self._length[rows]
        place = None  # where the tails still pushed sit in `tail` (None: all of them)
        for _ in range(COLLISION_PASSES):
            off = x[:, :, None] - a  # (m, 3, C) from each axis start, then from the closest point
            t = np.einsum("njc,njc->nc", off, ab if len(ab) == len(off) else np.broadcast_to(ab, off.shape))
            t *= inv
            np.maximum(t, 0.0, out=t)
            np.minimum(t, 1.0, out=t)
            off -= t[:, None] * ab
            dist2 = np.einsum("njc,njc->nc", off, off)
            if not (dist2 < r2).any():
                break
            depth = r - np.sqrt(dist2)  # -inf for the colliders a joint ignores
            worst = depth.argmax(axis=1)
            every = np.arange(len(x))
            hit = (depth[every, worst] > 0).nonzero()[0]
            if not len(hit):
                break
            if len(hit) < len(x):  # the others stay where they are
                x, r, r2, ln, head, fallback, off, dist2, worst = (
                    v[hit] for v in (x, r, r2, ln, head, fallback, off, dist2, worst))
                a, ab, inv = (v if len(v) == 1 else v[hit] for v in (a, ab, inv))
                place = hit if place is None else place[hit]
                every = every[:len(hit)]
            away, norm = off[every, :, worst], np.sqrt(dist2[every, worst])[:, None]
            closest = x - away
            if norm.min() > 1e-9:
                away /= norm
            else:
                away = np.where(norm > 1e-9, away / np.maximum(norm, 1e-9), fallback)
            x = _on_sphere(head, closest + away * r[every, worst, None], ln, fallback)
            if place is None:
                tail = x
            else:
                tail = tail.copy()
                tail[place] = x
        return tail

    def run(self, rot: np.ndarray, pos: np.ndarray, h: float, every: int = 1) -> np.ndarray:
        """Advance K = len(rot) steps of h seconds with the body at the world poses rot (K, D, 3, 3)
        and pos (K, D, 3) (float64) of the `drivers` joints in each step: what K calls of `step`
        do (to rounding), as a wavefront over the levels (module docstring). Returns
        (K // every, S, 3, 3) float64 local rotations of the simulated joints after every
        `every`-th step."""
        if not h > 0:
            raise DriveValueError(f"the time step must be positive, got {h}")
        steps, count, levels = len(rot), len(self.joints), len(self._levels)
        if rot.shape != (steps, len(self.drivers), 3, 3) or pos.shape != (steps, len(self.drivers), 3):
            raise DriveValueError(f"run needs rot (K, {len(self.drivers)}, 3, 3) and pos (K, {len(self.drivers)}, 3), "
                                  f"got {rot.shape}, {pos.shape}")
        local = np.empty((steps, count, 3, 3))
        if not count or not steps:
            return local[every - 1::every]
        order, roots, depth = self._order, self._roots, self._sorted_depth
        body_rot, body_pos = rot[:, self._root_driver], pos[:, self._root_driver]
        turns, at = rot[:, self._collider_driver], pos[:, self._collider_driver].transpose(0, 2, 1)
        starts, ends = (np.einsum("kcij,cj->kic", turns, np.array([getattr(c, end) for c in self.colliders],
                                                                   dtype=np.float64).reshape(-1, 3)) + at
                        for end in ("start", "end"))
        a, ab, inv = _capsule_axes(starts, ends)  # (K, 3, C), (K, 3, C), (K, C)
        # (S, 4, 2): the offset from the parent (a point) and the bone axis (a direction), homogeneous
        shifted = np.zeros((count, 4, 2))
        shifted[:, :3, 0], shifted[:, :3, 1], shifted[:, 3, 0] = self._offset[order], self._axis[order], 1.0
        keep = ((1.0 - self._drag[order]) ** (h / H_REF))[:, None]
        stiff, gravity = self._stiff[order, None], self._gravity[order]
        length, axis = self._length[order], self._axis[order]
        frames = np.empty((roots + count, 3, 4))  # [world rotation | position] of each joint's parent row
        body = np.concatenate([body_rot, body_pos[..., None]], axis=3)  # (K, roots, 3, 4)
        tails, prev = self._tails[order], self._prev[order]
        hh = h * h / H_REF
        columns = np.arange(count)
        pairs = _ContactPairs(self, body_pos, a, ab, inv)
        flat_a, flat_ab = (np.ascontiguousarray(v.transpose(0, 2, 1)).reshape(-1, 3) for v in (a, ab))  # (K·C, 3)
        flat_inv = inv.reshape(-1)
        for i in range(steps + levels - 1):
            lo = self._level_start[max(i - steps + 1, 0)]  # levels past their last step are done
            hi = self._level_start[min(i, levels - 1) + 1]  # levels below i have not started
            if i < steps:
                frames[:roots] = body[i]
            parent = frames[self._parent_row[lo:hi]]
            parent_rot = parent[..., :3]
            moved_rest = parent @ shifted[lo:hi]
            head, rest_dir = moved_rest[..., 0], moved_rest[..., 1]
            cur = tails[lo:hi]
            pull = stiff[lo:hi] * rest_dir + gravity[lo:hi]
            nxt = _on_sphere(head, cur + (cur - prev[lo:hi]) * keep[lo:hi] + pull * hh, length[lo:hi], rest_dir)
            step = i - depth[lo:hi]
            near = pairs.near(lo, hi, i, nxt, flat_a, flat_ab, flat_inv)
            if len(near):
                rows = step[near]
                nxt[near] = self._collide(order[lo:hi][near], head[near], nxt[near], rest_dir[near],
                                          a[rows], ab[rows], inv[rows])
            bone_dir = np.einsum("nji,nj->ni", parent_rot, nxt - head) / length[lo:hi, None]
            turn = _from_to(axis[lo:hi], bone_dir)
            local[step, columns[lo:hi]] = turn
            prev[lo:hi], tails[lo:hi] = cur, nxt
            frames[roots + lo:roots + hi, :, :3], frames[roots + lo:roots + hi, :, 3] = parent_rot @ turn, head
        self._tails[order], self._prev[order] = tails, prev
        return local[every - 1::every][:, self._place]


class _ContactPairs:
    """The (tail, collider) pairs of one `SpringRig.run` that can touch: a pair is left out when
    the collider never comes within the tail's reach plus its span (`SpringRig._span`) of the
    chain's body parent over the run's steps. Pairs are in level order of their joints."""

    def __init__(self, rig: "SpringRig", body_pos: np.ndarray, a: np.ndarray, ab: np.ndarray, inv: np.ndarray):
        # (K, roots, C) distance of each chain's body parent from each collider axis in each step
        off = body_pos[..., None] - a[:, None]
        t = np.clip(np.einsum("krjc,kjc->krc", off, ab) * inv[:, None], 0.0, 1.0)
        nearest = np.sqrt(np.einsum("krjc,krjc->krc", *(off - t[:, :, None] * ab[:, None],) * 2)).min(axis=0)
        reach = rig.reach[rig._order]
        close = (reach > 0) & (nearest[rig._root_of] - rig._span[:, None] < reach + 1e-6)  # (S, C)
        self.row, self.col = np.nonzero(close)
        self.start = np.searchsorted(self.row, np.arange(len(close) + 1))
        # a pair's row in the (K·C, 3) flattened axes in iteration i: i·C - back
        self.back = rig._sorted_depth[self.row] * close.shape[1] - self.col
        self.reach2 = reach[self.row, self.col] ** 2
        self.cols = close.shape[1]

    def near(self, lo: int, hi: int, i: int, tails: np.ndarray, a: np.ndarray, ab: np.ndarray,
             inv: np.ndarray) -> np.ndarray:
        """Rows of tails (hi - lo, 3) (joints lo..hi-1 in level order, joint at depth d in step
        i - d) inside one of their colliders: a, ab (K·C, 3), inv (K·C,) (`_capsule_axes` of
        each step, step-major)."""
        p0, p1 = self.start[lo], self.start[hi]
        if p0 == p1:
            return self.row[:0]
        row, at = self.row[p0:p1] - lo, i * self.cols - self.back[p0:p1]
        along = ab[at]  # (P, 3)
        off = tails[row] - a[at]
        t = np.einsum("pj,pj->p", off, along) * inv[at]
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        off -= t[:, None] * along
        inside = np.einsum("pj,pj->p", off, off) < self.reach2[p0:p1]
        return np.unique(row[inside]) if inside.any() else self.row[:0]


def _capsule_axes(starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Collider axes from starts to ends (..., 3, C) as `SpringRig._collide` reads them:
    (starts, ends - starts, 1 / squared length (..., C))."""
    ab = ends - starts
    return starts, ab, 1.0 / np.maximum(np.einsum("...jc,...jc->...c", ab, ab), 1e-18)


def simulate(motion: Motion, skeleton: Skeleton, params: Mapping[str, SpringParams] | None = None,
             substeps: int | None = None, colliders: tuple[Capsule, ...] | None = None) -> Motion:
    """`motion` (over the rig's joints, e.g. `retarget(...).motion`) with the secondary joints'
    local rotations replaced by the spring simulation (their input rotations and translations are
    not used; they hang at their rest offsets); everything else is kept. The springs start settled
    at frame 0 (identity rotations unless a collider pushes a tail out of the first pose).
    substeps: fixed steps per frame (default ceil(SIM_HZ / fps)); params, colliders: as for
    `SpringRig`. The frames of `simulate_chunks`, put together."""
    rotations = np.concatenate([r for _, r in simulate_chunks(motion, skeleton, params, substeps, colliders,
                                                              chunk_frames=SIMULATE_CHUNK_FRAMES)])
    return _with_rotations(motion, rotations)


def simulate_chunks(motion: Motion, skeleton: Skeleton, params: Mapping[str, SpringParams] | None = None,
                    substeps: int | None = None, colliders: tuple[Capsule, ...] | None = None,
                    chunk_frames: int = CHUNK_FRAMES) -> Iterator[tuple[int, np.ndarray]]:
    """`simulate`, a chunk of frames at a time, for showing a clip while it is simulated: yields
    (first frame, (n, J, 4) float32 local rotations of that frame and the next n - 1), first frame
    0 alone (the settled start), then `chunk_frames` frames at a time. Arguments as for `simulate`."""
    steps = _substeps(motion, skeleton, substeps)
    rig = SpringRig(skeleton, params, colliders)
    h = 1.0 / (motion.fps * steps)
    drivers = rig.drivers
    world = motion.global_transforms(0).astype(np.float64)[0]
    rotations = motion.rotations[:1].copy()
    rotations[0, rig.joints] = rig.reset(world[:, :3, :3], world[:, :3, 3]).rotations
    yield 0, rotations
    last = world[drivers]  # (D, 4, 4) the previous frame's driving poses
    blend = (np.arange(1, steps + 1) / steps)[None, :, None, None]  # (1, steps, 1, 1) substep weights
    for start in range(1, motion.frame_count, max(int(chunk_frames), 1)):
        stop = min(start + max(int(chunk_frames), 1), motion.frame_count)
        world = np.concatenate([last[None], motion.global_transforms(slice(start, stop)).astype(np.float64)[:, drivers]])
        last = world[-1]
        quats = matrix_to_quat(world[..., :3, :3])  # (n + 1, D, 4)
        q0, q1 = quats[:-1, None], quats[1:, None]
        q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
        rot = quat_to_matrix(normalize_quats((1 - blend) * q0 + blend * q1)).reshape(-1, len(drivers), 3, 3)
        p0, p1 = world[:-1, None, :, :3, 3], world[1:, None, :, :3, 3]
        pos = ((1 - blend) * p0 + blend * p1).reshape(-1, len(drivers), 3)
        rotations = motion.rotations[start:stop].copy()
        rotations[:, rig.joints] = matrix_to_quat(rig.run(rot, pos, h, every=steps))
        yield start, rotations


def simulate_stepwise(motion: Motion, skeleton: Skeleton, params: Mapping[str, SpringParams] | None = None,
                      substeps: int | None = None, colliders: tuple[Capsule, ...] | None = None) -> Motion:
    """The reference for `simulate`: the same result, from one `SpringRig.step` per step with
    the body pose interpolated for that step (slow: the tests and bench/springs.py compare the two)."""
    steps = _substeps(motion, skeleton, substeps)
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
    return _with_rotations(motion, rotations)


def _substeps(motion: Motion, skeleton: Skeleton, substeps: int | None) -> int:
    """Steps per frame (default ceil(SIM_HZ / fps)), after checking the motion is over the rig."""
    if motion.joint_names != skeleton.names:
        raise DriveValueError("the motion's joints are not the rig's joints (retarget it first)")
    steps = int(math.ceil(SIM_HZ / motion.fps - 1e-9)) if substeps is None else int(substeps)
    if steps < 1:
        raise DriveValueError(f"substeps must be at least 1, got {substeps}")
    return steps


def _with_rotations(motion: Motion, rotations: np.ndarray) -> Motion:
    """`motion` with these (T, J, 4) local rotations."""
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
    norm = np.sqrt(np.einsum("ni,ni->n", d, d))
    if norm.min(initial=1.0) > 1e-12:
        return head + d * (length / norm)[:, None]
    unit = np.where(norm[:, None] > 1e-12, d / np.maximum(norm, 1e-12)[:, None], fallback)
    return head + unit * length[:, None]


_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])  # u × v = u[_NEXT] v[_AFTER] - u[_AFTER] v[_NEXT]
#: (3, 9): w @ _CROSS is the flattened cross-product matrix [w]×.
_CROSS = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], dtype=np.float64)
_EYE9 = np.eye(3).reshape(9)


def _from_to(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3, 3) shortest rotations taking unit vectors u (n, 3) to v (n, 3) (v renormalised):
    c·I + [w]× + w·wᵀ / (1 + c) with c = u·v, w = u × v; opposite vectors turn by π about an
    axis perpendicular to u."""
    v = v / np.maximum(np.sqrt(np.einsum("ni,ni->n", v, v)), 1e-12)[:, None]
    c = np.einsum("ni,ni->n", u, v)
    w = u[:, _NEXT] * v[:, _AFTER] - u[:, _AFTER] * v[:, _NEXT]
    flip = 1.0 + c < 1e-9
    scaled = w / np.where(flip, 1.0, 1.0 + c)[:, None]
    m = (w[:, :, None] * scaled[:, None, :]).reshape(-1, 9) + w @ _CROSS + c[:, None] * _EYE9
    if flip.any():
        other = np.where(np.abs(u[flip, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        axis = np.cross(u[flip], other)
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        m[flip] = (2.0 * axis[:, :, None] * axis[:, None, :]).reshape(-1, 9) - _EYE9
    return m.reshape(-1, 3, 3)

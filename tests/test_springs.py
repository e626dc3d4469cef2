"""Spring bones: chains, parameters, colliders, rest, gravity, leg collisions, energy, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from drive_core.animation.colliders import body_colliders, segment_distance
from drive_core.pose import skeleton_motion
from drive_core.animation.procedural import reference_skeleton, walk_cycle
from drive_core.animation.retarget import retarget
from drive_core.animation.springs import H_REF, SpringRig, find_chains, simulate, simulate_chunks, simulate_stepwise
from drive_core.spring_params import SpringParams, default_params
from drive_core.data.synthetic import SyntheticConfig, generate_character
from drive_core.errors import DriveValueError
from drive_core.skeleton import Skeleton
from drive_core.rotation import matrix_to_quat

BODY = reference_skeleton()
HEAD = BODY.index("J_Bip_C_Head")
LEG_COLLIDERS = ("L_upper_leg", "R_upper_leg", "L_lower_leg", "R_lower_leg")


def ponytail(count: int, branch: bool = False) -> Skeleton:
    """The reference body with a horizontal hair chain of `count` joints, 6 cm apart, sticking
    out backward from above the head (clear of the head sphere); branch: a second joint off its
    first joint."""
    start = BODY.positions[HEAD] + np.array([0.0, 0.13, -0.12])
    positions = [start + [0.0, 0.0, -0.06 * k] for k in range(count)]
    parents = [HEAD] + [len(BODY) + k for k in range(count - 1)]
    names = [f"J_Sec_Hair1_{k + 1:02d}" for k in range(count)]
    if branch:
        positions.append(start + [0.05, 0.0, -0.05])
        parents.append(len(BODY))
        names.append("J_Sec_Hair2_01")
    return Skeleton(BODY.names + tuple(names), np.concatenate([BODY.parents, parents]),
                    np.concatenate([BODY.positions, positions]), BODY.groups + ("hair",) * len(names))


def still(skeleton: Skeleton, frames: int, fps: float, shift: np.ndarray | None = None):
    """A Motion over the rig at rest for `frames` frames; shift (frames, 3): root offsets."""
    root = np.repeat(skeleton.positions[:1].astype(np.float64), frames, axis=0)
    if shift is not None:
        root = root + shift
    return skeleton_motion(skeleton, np.tile([1.0, 0.0, 0.0, 0.0], (frames, len(skeleton), 1)), root, fps)


def nudge(frames: int, fps: float) -> np.ndarray:
    """(frames, 3) root offsets: 15 cm sideways and back within the first 0.3 s, then still."""
    t = np.arange(frames) / fps
    return np.stack([0.15 * np.sin(np.pi * np.clip(t / 0.3, 0, 1)), 0 * t, 0 * t], axis=1)


@pytest.fixture(scope="module")
def skirted():
    """A synthetic character in a long skirt (and whatever hair it drew) and its walk."""
    character = generate_character(3, 500, SyntheticConfig(lower_kinds=("skirt_long",)))
    motion = retarget(walk_cycle(30, 2.2), character.skeleton).motion
    return character, motion


def test_chains_and_virtual_tails():
    sk = ponytail(3, branch=True)
    chains = find_chains(sk)
    first = len(BODY)
    assert [(c.parent, c.joints, c.group) for c in chains] == [
        (HEAD, (first, first + 1, first + 2), "hair"), (first, (first + 3,), "hair")]
    rig = SpringRig(sk)
    # the last joint continues its incoming bone with its length
    np.testing.assert_allclose(rig.rest_tails[2], sk.positions[first + 2] + [0.0, 0.0, -0.06], atol=1e-6)
    np.testing.assert_allclose(rig.rest_tails[0], sk.positions[first + 1], atol=1e-6)


def test_params_defaults_and_overrides():
    hair, cloth = default_params("hair"), default_params("cloth")
    assert cloth.stiffness > hair.stiffness and cloth.gravity_power > hair.gravity_power
    assert cloth.hit_radius > hair.hit_radius
    with pytest.raises(DriveValueError):
        default_params("body")
    with pytest.raises(DriveValueError):
        SpringParams(drag=1.5)
    assert SpringParams(gravity_dir=(0, -2, 0)).gravity_dir == (0.0, -1.0, 0.0)
    sk = ponytail(2, branch=True)
    stiff = SpringParams(stiffness=3.0)
    rig = SpringRig(sk, {"J_Sec_Hair2_01": stiff, "hair": SpringParams(stiffness=0.5)})
    np.testing.assert_allclose(rig._stiff, [0.5, 0.5, 3.0])
    with pytest.raises(DriveValueError):
        SpringRig(sk, {"J_Sec_Nope": stiff})


def test_colliders_from_body_and_points():
    capsules = {c.name: c for c in body_colliders(BODY)}
    assert set(LEG_COLLIDERS) | {"hips", "spine", "chest", "upper_chest", "head"} <= set(capsules)
    thigh = capsules["L_upper_leg"]
    np.testing.assert_allclose(thigh.end - thigh.start, BODY.positions[BODY.index("J_Bip_L_LowerLeg")]
                               - BODY.positions[BODY.index("J_Bip_L_UpperLeg")], atol=1e-6)
    head = capsules["head"]
    np.testing.assert_array_equal(head.start, head.end)
    # points 7 cm around the thigh axis fit its radius (within the clamp)
    a, b = thigh.start + BODY.positions[thigh.joint], thigh.end + BODY.positions[thigh.joint]
    angle = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.stack([0.07 * np.cos(angle), 0 * angle, 0.07 * np.sin(angle)], axis=1)
    points = np.concatenate([a + f * (b - a) + ring for f in (0.3, 0.5, 0.7)])
    fitted = {c.name: c for c in body_colliders(BODY, points)}
    assert fitted["L_upper_leg"].radius == pytest.approx(0.07, abs=1e-6)
    assert fitted["R_upper_leg"].radius == capsules["R_upper_leg"].radius


def test_rest_stays_at_rest(skirted):
    character, _ = skirted
    sk = character.skeleton
    weightless = {g: SpringParams(stiffness=d.stiffness, drag=d.drag, hit_radius=d.hit_radius)
                  for g, d in ((g, default_params(g)) for g in ("hair", "cloth", "accessory"))}
    out = simulate(still(sk, 20, 30), sk, weightless)
    sim = ~sk.group_mask("body")
    assert sim.sum() > 20
    np.testing.assert_allclose(out.rotations[:, sim], np.tile([1.0, 0, 0, 0], (20, sim.sum(), 1)), atol=1e-6)


def test_gravity_settles_a_horizontal_chain_downward():
    sk = ponytail(4)
    rig = SpringRig(sk, {"hair": SpringParams(stiffness=0.05, drag=0.4, gravity_power=1.0)}, colliders=())
    pose = skeleton_motion(sk).global_transforms()[0].astype(np.float64)
    rig.reset(pose[:, :3, :3], pose[:, :3, 3])
    speeds = []
    for _ in range(3 * 240):
        state = rig.step(pose[:, :3, :3], pose[:, :3, 3], 1 / 240)
        speeds.append(np.linalg.norm(state.velocities, axis=1).max())
    assert max(speeds) > 0.5 and max(speeds[-24:]) < 1e-4
    heads = np.concatenate([sk.positions[len(BODY):len(BODY) + 1], state.tails[:-1]])
    bones = (state.tails - heads) / np.linalg.norm(state.tails - heads, axis=1, keepdims=True)
    assert (bones[:, 1] < -0.95).all()
    # simulate() over a still clip ends in the same place
    out = simulate(still(sk, 72, 24), sk, {"hair": SpringParams(stiffness=0.05, drag=0.4, gravity_power=1.0)},
                   colliders=())
    np.testing.assert_allclose(rig.posed_tails(out)[-1], state.tails, atol=2e-3)


def test_skirt_stays_out_of_the_legs_over_a_walk(skirted):
    character, motion = skirted
    sk = character.skeleton
    out = simulate(motion, sk)
    rig = SpringRig(sk)
    skirt = np.array(["Skirt" in sk.names[j] for j in rig.joints])
    assert skirt.sum() >= 16
    tails = rig.posed_tails(out).astype(np.float64)[:, skirt]
    world = out.global_transforms().astype(np.float64)
    swing = 2 * np.degrees(np.arccos(np.clip(np.abs(out.rotations[1:, rig.joints[skirt], 0]), 0, 1)))
    assert swing.max() > 10  # the skirt moves
    for c, capsule in enumerate(rig.colliders):
        if capsule.name not in LEG_COLLIDERS:
            continue
        assert (rig.reach[skirt, c] >= capsule.radius).all()
        rot, pos = world[:, capsule.joint, :3, :3], world[:, capsule.joint, :3, 3]
        a = np.einsum("tij,j->ti", rot, capsule.start) + pos
        b = np.einsum("tij,j->ti", rot, capsule.end) + pos
        dist, _ = segment_distance(tails, a[:, None], b[:, None])
        assert dist.min() >= capsule.radius - 1e-3, capsule.name
    # without colliders the same walk does push skirt tails into the legs
    free = rig.posed_tails(simulate(motion, sk, colliders=())).astype(np.float64)[:, skirt]
    deepest = 0.0
    for capsule in rig.colliders:
        if capsule.name in LEG_COLLIDERS:
            rot, pos = world[:, capsule.joint, :3, :3], world[:, capsule.joint, :3, 3]
            a = np.einsum("tij,j->ti", rot, capsule.start) + pos
            b = np.einsum("tij,j->ti", rot, capsule.end) + pos
            deepest = max(deepest, capsule.radius - segment_distance(free, a[:, None], b[:, None])[0].min())
    assert deepest > 0.01


def _energy_run(sk: Skeleton, params: SpringParams, fps: float, substeps: int):
    """Kinetic and mechanical energy proxies per step after a 0.1 s sideways shake of the body,
    the size of the latter's float32 rounding, and the step."""
    rig = SpringRig(sk, {"hair": params}, colliders=())
    pose = skeleton_motion(sk).global_transforms()[0].astype(np.float64)
    rot, pos = pose[:, :3, :3], pose[:, :3, 3]
    rig.reset(rot, pos)
    h = 1.0 / (fps * substeps)
    body = slice(0, len(BODY))
    pull = (rig._stiff[:, None] * np.einsum("nij,nj->ni", rot[sk.parents[rig.joints]], rig._axis)
            + rig._gravity) / H_REF  # (S, 3) the constant acceleration of a tail under a still body
    kinetic, mechanical, rounding = [], [], 0.0
    for i in range(int(round(2.5 / h))):
        moved = pos.copy()
        if i * h < 0.1:
            moved[body] += [0.1 * np.sin(2 * np.pi * i * h / 0.1), 0.0, 0.0]
        state = rig.step(rot, moved, h)
        if i * h >= 0.1:
            v = state.velocities.astype(np.float64)
            kinetic.append(np.sum(v * v))
            mechanical.append(0.5 * np.sum(v * v) - np.sum(pull * state.tails))
            rounding = 1e-6 * np.sum(np.abs(pull * state.tails))  # float32 rounding of the state
    return np.array(kinetic), np.array(mechanical), rounding, h


@pytest.mark.parametrize("fps,substeps", [(24, 1), (24, 10), (60, 4), (120, 1)])
def test_energy_does_not_grow(fps, substeps):
    params = default_params("hair")
    # one bone under a still body: kinetic + potential of its constant pull never grows
    _, mechanical, rounding, _ = _energy_run(ponytail(1), params, fps, substeps)
    assert np.diff(mechanical).max() <= rounding < 1e-2 * np.ptp(mechanical)
    # without pull the kinetic energy itself never grows
    kinetic, _, _, _ = _energy_run(ponytail(1), SpringParams(stiffness=0.0, drag=0.3), fps, substeps)
    assert np.diff(kinetic).max() <= 1e-9 * kinetic[0]
    # a chain trades energy between its joints and with the pull, so the kinetic proxy swings;
    # its envelope (largest value per 0.1 s) never grows and it dies away
    kinetic, _, _, h = _energy_run(ponytail(4), params, fps, substeps)
    window = int(round(0.1 / h))
    envelope = kinetic[: len(kinetic) // window * window].reshape(-1, window).max(axis=1)
    assert np.diff(envelope).max() <= 1e-6 * kinetic[0]
    assert kinetic[-1] < 1e-8 * kinetic[0]


def test_deterministic_and_frame_rate_stable(skirted):
    character, motion = skirted
    sk = character.skeleton
    first, second = simulate(motion, sk), simulate(motion, sk)
    np.testing.assert_array_equal(first.rotations, second.rotations)
    chain = ponytail(4)
    params = {"hair": SpringParams(stiffness=0.5, drag=0.4, gravity_power=0.5)}
    rig = SpringRig(chain, params)
    settled = {}
    for fps in (24, 60, 120):
        frames = int(2.0 * fps) + 1
        for substeps in (1, None):
            out = simulate(still(chain, frames, fps, nudge(frames, fps)), chain, params, substeps=substeps)
            settled[fps, substeps] = rig.posed_tails(out)[-1]
    ref = settled[60, None]
    for key, tails in settled.items():
        assert np.abs(tails - ref).max() < 3e-3, key


def test_walk_agrees_across_frame_rates(skirted):
    character, _ = skirted
    sk = character.skeleton
    rig = SpringRig(sk)
    base = retarget(walk_cycle(120, 1.1), sk).motion
    tails = {fps: rig.posed_tails(simulate(base.resampled(fps), sk))[:: fps // 12] for fps in (24, 60, 120)}
    count = min(len(t) for t in tails.values())
    assert count >= 12
    for fps in (24, 60):
        assert np.abs(tails[fps][:count] - tails[120][:count]).max() < 3e-3, fps


def test_a_rig_without_secondary_joints_is_unchanged():
    motion = walk_cycle(30, 0.5)
    out = simulate(motion, BODY)
    np.testing.assert_array_equal(out.rotations, motion.rotations)
    np.testing.assert_array_equal(out.root_translation, motion.root_translation)
    with pytest.raises(DriveValueError):
        simulate(motion, ponytail(2))


def jittered(motion, seed: int):
    """`motion` with every body rotation turned a random few degrees per frame and the root
    shaken by up to 3 cm: a random motion that still looks like a body moving."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(scale=0.05, size=motion.rotations.shape)
    noise[..., 0] = 0.0
    root = motion.root_translation + rng.uniform(-0.03, 0.03, size=motion.root_translation.shape)
    return type(motion)(motion.joint_names, motion.parents, motion.offsets, motion.rotations + noise, root, motion.fps)


@pytest.mark.parametrize("seed,fps", [(6, 30), (2, 60)])
def test_the_wavefront_equals_the_reference_steps(seed, fps):
    character = generate_character(seed, 500)
    sk = character.skeleton
    motion = jittered(retarget(walk_cycle(fps, 1.0), sk).motion, seed)
    colliders = body_colliders(sk, character.skin.points)
    fast = simulate(motion, sk, colliders=colliders)
    reference = simulate_stepwise(motion, sk, colliders=colliders)
    rig = SpringRig(sk, colliders=colliders)
    moved = rig.posed_tails(reference) - rig.posed_tails(reference)[:1]
    assert np.abs(moved).max() > 0.05  # the tails swing
    assert np.abs(rig.posed_tails(fast).astype(np.float64) - rig.posed_tails(reference)).max() < 1e-6
    # the same frames a chunk at a time, for showing a clip while it is simulated
    chunks = list(simulate_chunks(motion, sk, colliders=colliders, chunk_frames=7))
    assert [start for start, _ in chunks] == [0, *range(1, motion.frame_count, 7)] and len(chunks[0][1]) == 1
    np.testing.assert_allclose(np.concatenate([r for _, r in chunks]), fast.rotations, atol=1e-6)


def test_run_equals_step_on_a_branching_chain_with_colliders():
    """Many steps at once (`run`) against one `step` at a time, the body shaken at random: a branch
    (a joint whose head is not its parent's tail) and tails pushed by the head sphere."""
    sk = ponytail(4, branch=True)
    params = {"hair": SpringParams(stiffness=0.3, drag=0.2, gravity_power=1.0, hit_radius=0.05)}
    fast, reference = SpringRig(sk, params), SpringRig(sk, params)
    pose = skeleton_motion(sk).global_transforms()[0].astype(np.float64)
    rng = np.random.default_rng(1)
    steps = 200
    shake = np.cumsum(rng.normal(scale=0.004, size=(steps, 3)), axis=0)
    pos = np.repeat(pose[None, :, :3, 3], steps, axis=0)
    pos[:, :len(BODY)] += shake[:, None]
    rot = np.repeat(pose[None, :, :3, :3], steps, axis=0)
    for rig in (fast, reference):
        rig.reset(pose[:, :3, :3], pose[:, :3, 3])
    local = fast.run(rot[:, fast.drivers], pos[:, fast.drivers], 1 / 240, every=10)
    tails = []
    for k in range(steps):
        state = reference.step(rot[k], pos[k], 1 / 240)
        if k % 10 == 9:
            tails.append(state.tails)
            quat = matrix_to_quat(local[k // 10])
            np.testing.assert_allclose(np.abs(np.sum(quat * state.rotations, axis=1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(fast._tails, reference._tails, atol=1e-6)
    assert np.abs(np.diff(np.array(tails), axis=0)).max() > 1e-3  # they moved


def test_the_studio_plays_a_clip_while_simulating_it_and_shows_what_export_writes(tmp_path):
    """app.playback.ClipStream: the frames it streams are the library's clip (clip_for_rig, as
    export and animate make it); the play head waits at the last frame ready and runs on after."""
    from app.playback import ClipStream, Playback, StreamedClip
    from drive_core.pose import skinning_matrices
    from drive_core.rig import read_rig
    from drive_core.workflows.character import clip_for_rig
    from rigged_fixtures import WALK, write_rigged_character

    rig = read_rig(write_rigged_character(tmp_path).splat_rig)
    clip = ClipStream(rig, WALK).run()
    expected = clip_for_rig(rig.skeleton, WALK, points=rig.skin.points, springs=rig.springs)
    assert clip.ready == clip.frames == expected.frame_count and clip.fps == expected.fps
    wanted = skinning_matrices(expected, rig.skeleton)
    for frame in (0, 1, clip.frames // 2, clip.frames - 1):
        np.testing.assert_allclose(clip.matrices_at(frame), wanted[frame], atol=1e-5)

    partial = StreamedClip(clip.path, clip.motion, rig)
    partial.add(0, clip.rotations[:5])
    pb = Playback()
    pb.set_clip(partial)
    pb.play()
    pb.advance(10.0)
    assert pb.playing and pb.frame == 4  # waits for the simulation
    pb.seek(clip.frames - 1)
    assert pb.frame == 4
    np.testing.assert_allclose(pb.matrices(), wanted[4], atol=1e-5)
    partial.add(5, clip.rotations[5:])
    pb.advance((clip.frames - 3.5) / clip.fps)  # past the end: loops
    assert pb.playing and pb.frame == 0

    cancelled = ClipStream(rig, WALK)
    cancelled.cancel()
    assert cancelled.run() is None and cancelled.clip is None


@pytest.mark.filterwarnings("ignore:.*declared frames")  # the Boxing file has one row too many
def test_the_motion_control_plays_a_pick_at_once_swaps_clips_and_remakes_after_an_edit(tmp_path):
    """app.motion_control.MotionControl without a window: a picked clip plays once its first
    frame is ready (before it is all simulated for a long one), a second pick replaces it, and
    a spring setting edited while it plays drops it and makes it again, still playing."""
    import time

    from app.document_state import DocumentState
    from app.motion_control import REBAKE_AFTER_S, MotionControl
    from app.state import AppState
    from drive_core.io import load_gaussians
    from rigged_fixtures import WALK, write_rigged_character

    files = write_rigged_character(tmp_path)
    state = AppState()
    state.open_document(files.splats, load_gaussians(files.splats))
    state.load_rig(files.splat_rig)
    motion = MotionControl(DocumentState(state, lambda j: None, lambda: None, lambda: None))

    def run_until(condition, seconds: float = 120.0) -> None:
        deadline = time.monotonic() + seconds
        while not condition():
            assert time.monotonic() < deadline, "timed out"
            motion.update(0.0)
            time.sleep(0.005)

    try:
        long_clip = shared_file_or_walk()
        motion.bake(long_clip)
        run_until(lambda: motion.playback.clip is not None)
        clip = motion.playback.clip
        assert motion.playback.playing and motion.first_frame_s is not None and not motion.loading
        assert clip.path == long_clip and (clip.ready < clip.frames or long_clip == WALK)
        motion.bake(WALK)  # picked while the first one is still being simulated
        run_until(lambda: motion.current_clip() == WALK and not motion.baking)
        assert motion.playback.playing and motion.playback.clip.ready == motion.playback.clip.frames
        hair = next(j for j, g in enumerate(state.rig.skeleton.groups) if g == "hair")
        state.edit("set_spring_params", hair, SpringParams(stiffness=2.0))
        motion.update(0.0)
        assert motion.playback.clip is None  # made for the old settings: dropped
        time.sleep(REBAKE_AFTER_S)
        run_until(lambda: motion.playback.clip is not None and not motion.baking)
        assert motion.current_clip() == WALK and motion.playback.playing
    finally:
        motion.shutdown()


def shared_file_or_walk():
    """The long shared Boxing clip (30.7 s), or the bundled walk on a fresh clone."""
    from conftest import SHARED_DATA
    from rigged_fixtures import WALK

    path = SHARED_DATA / "bvh" / "assimp_Boxing_Toes.bvh"
    return path if path.is_file() else WALK

"""Procedural clothing with secondary chains: skirts (short, long, pleated; also the skirt of a
dress), long coats open at the front, capes, bell sleeves and ribbons with hanging tails.

Skirt-like shells are surfaces of revolution about the hips' axis laid just outside the legs
and split into angular sectors, one per chain; weights blend linearly between neighbouring
chains around the body and between consecutive joints down each chain.
"""

from __future__ import annotations

import numpy as np

from drive_core.data.anatomy import Anatomy
from drive_core.data.chains import (Chain, Part, along_weights, arc_length, around_weights, chain_joint_params,
                                    grid_faces, merge_parts, rigid_part, sample_polyline, tube)
from drive_core.errors import DriveValueError

SKIRT_KINDS = ("skirt_short", "skirt_long", "skirt_pleated", "dress", "coat")
GAP = 0.012  # metres between the body and a garment
ROW_STEP = 0.015  # metres between rows of a garment grid
HANG_START = 0.3  # fraction of a sleeve's length where its hanging part (and chain) begins


def _side(x: float) -> str:
    return "L" if x > 0 else "R"


def _sector(theta: float) -> str:
    """Front, Side or Back by the angle from +Z."""
    angle = np.arccos(np.clip(np.cos(theta), -1, 1))
    return "Front" if angle < np.pi / 3 else "Side" if angle < 2 * np.pi / 3 else "Back"


def _chain_names(prefix: str, thetas: np.ndarray, depth: int) -> list[tuple[str, ...]]:
    """VRoid-style names J_Sec_{L,R}_{prefix}{Front,Side,Back}{depth}_{index:02} per chain."""
    counts: dict[tuple[str, str], int] = {}
    out = []
    for th in thetas:
        key = (_side(float(np.sin(th))), _sector(float(th)))
        counts[key] = counts.get(key, 0) + 1
        out.append(tuple(f"J_Sec_{key[0]}_{prefix}{key[1]}{d + 1}_{counts[key]:02d}" for d in range(depth)))
    return out


def _periodic_smooth(r: np.ndarray, passes: int) -> np.ndarray:
    """Rows of r (R, C) averaged with their circular neighbours `passes` times."""
    for _ in range(passes):
        r = 0.25 * np.roll(r, 1, axis=1) + 0.5 * r + 0.25 * np.roll(r, -1, axis=1)
    return r


def _shell_radius(anat: Anatomy, y: np.ndarray, theta: np.ndarray, flare: float) -> np.ndarray:
    """(R, C) radius of a hanging shell at heights y (R,) (top first) and azimuths theta (C,):
    outside the body by GAP, never narrower than the row above plus `flare` per metre of drop."""
    body = anat.hips.at(y[:, None], theta[None, :])
    body = np.maximum(body, np.roll(body, 2, axis=1))
    body = np.maximum(body, np.roll(body, -2, axis=1)) + GAP
    r = np.empty_like(body)
    r[0] = body[0]
    for i in range(1, len(y)):
        r[i] = np.maximum(body[i], r[i - 1] + flare * (y[i - 1] - y[i]))
    return np.maximum(_periodic_smooth(r, 3), body)


def build_skirt(anat: Anatomy, kind: str, rng: np.random.Generator, rgb, budget: int) -> Part | None:
    """A skirt-like shell of `kind` (SKIRT_KINDS) with its chains hanging from J_Bip_C_Hips, or
    None when `budget` can't hold two joints per chain for at least 4 chains."""
    if kind not in SKIRT_KINDS:
        raise DriveValueError(f"unknown skirt kind {kind!r}: use one of {', '.join(SKIRT_KINDS)}")
    hips, spine, knee = anat.j("C_Hips"), anat.j("C_Spine"), anat.j("L_LowerLeg")
    foot = anat.j("L_Foot")
    top = hips[1] + rng.uniform(0.3, 0.9) * (spine[1] - hips[1])
    if kind == "skirt_short":
        hem = top - rng.uniform(0.2, 0.42) * (top - knee[1])
        flare, chains, depth = rng.uniform(0.25, 0.6), int(rng.choice([6, 8, 10, 12])), int(rng.integers(2, 4))
    elif kind == "skirt_pleated":
        hem = top - rng.uniform(0.35, 0.8) * (top - knee[1])
        flare, chains, depth = rng.uniform(0.25, 0.6), int(rng.choice([6, 8, 10, 12])), int(rng.integers(2, 4))
    elif kind == "skirt_long":
        hem = knee[1] - rng.uniform(0.3, 0.8) * (knee[1] - foot[1])
        flare, chains, depth = rng.uniform(0.12, 0.3), int(rng.choice([8, 10, 12])), int(rng.integers(3, 6))
    elif kind == "dress":
        hem = knee[1] + rng.uniform(-0.5, 0.5) * (knee[1] - foot[1])
        flare, chains, depth = rng.uniform(0.15, 0.45), int(rng.choice([6, 8, 10, 12])), int(rng.integers(3, 5))
    else:
        hem = knee[1] - rng.uniform(0.0, 0.6) * (knee[1] - foot[1])
        flare, chains, depth = rng.uniform(0.08, 0.2), int(rng.choice([6, 8, 10])), int(rng.integers(3, 5))
    while chains * depth > budget and depth > 2:
        depth -= 1
    while chains * depth > budget and chains > 4:
        chains -= 2
    if chains * depth > budget:
        return None

    rows = max(4, int(np.ceil((top - hem) / ROW_STEP)) + 1)
    y = np.linspace(top, hem, rows)
    around = (np.arange(96) + 0.5) * 2 * np.pi / 96
    r = _shell_radius(anat, y, around, flare)
    if kind == "coat":  # open at the front: a strip from one side of the opening round to the other
        opening = rng.uniform(0.2, 0.4)
        theta = np.linspace(opening, 2 * np.pi - opening, 64)
        r = np.array([np.interp(theta, around, row, period=2 * np.pi) for row in r])
        step = (theta[-1] - theta[0]) / chains
        chain_theta = theta[0] + step * (np.arange(chains) + 0.5)
    else:
        theta = around
        chain_theta = (np.arange(chains) + 0.5) * 2 * np.pi / chains
    if kind == "skirt_pleated":
        pleats = int(rng.integers(10, 19))
        zigzag = np.abs(((theta * pleats / (2 * np.pi)) % 1.0) * 2 - 1)
        r = r * (1 + 0.06 * np.linspace(0.3, 1.0, rows)[:, None] * zigzag[None, :])
    cx, cz = anat.hips.cx, anat.hips.cz
    grid = np.stack([cx + r * np.sin(theta), np.broadcast_to(y[:, None], r.shape), cz + r * np.cos(theta)], axis=-1)
    faces = grid_faces(rows, len(theta), wrap=kind != "coat")

    # chain joints run down the shell's meridian at each chain azimuth; the open coat blends
    # like a strip (all on the outermost chain at its edges), a skirt wraps round
    period = None if kind == "coat" else 2 * np.pi
    meridians = [_column_at(grid, theta, float(th), period) for th in chain_theta]
    across = along_weights(theta, chain_theta) if kind == "coat" else around_weights(theta, chain_theta)
    names = _chain_names("CoatSkirt" if kind == "coat" else "Skirt", chain_theta, depth)
    joints, weights, out_chains = _sheet_rig(grid, across, meridians, names, "J_Bip_C_Hips")
    return Part(kind, grid.reshape(-1, 3), faces, rgb, joints, weights, out_chains)


def _sheet_rig(grid: np.ndarray, across: np.ndarray, meridians: list[np.ndarray], names: list[tuple[str, ...]],
               parent: str) -> tuple[tuple[str, ...], np.ndarray, tuple[Chain, ...]]:
    """Chains running down the columns of a vertex grid (R, C, 3): chain k's joints spread
    along its meridian (R, 3) named names[k]; across (C, K) blends the grid columns between
    chains. Returns the joint names, weights (R * C, joints) and the chains."""
    rows = grid.shape[0]
    column_u = arc_length_rows(grid).ravel()
    blocks, chains = [], []
    for k, (meridian, chain_names) in enumerate(zip(meridians, names)):
        length = float(arc_length(meridian)[-1])
        params = chain_joint_params(length, len(chain_names))
        blocks.append(np.tile(across[:, k], rows)[:, None] * along_weights(column_u * length, params))
        chains.append(Chain(chain_names, parent, sample_polyline(meridian, params), "cloth"))
    weights = np.concatenate(blocks, axis=1)
    return tuple(n for chain_names in names for n in chain_names), weights / weights.sum(axis=1, keepdims=True), \
        tuple(chains)


def arc_length_rows(grid: np.ndarray) -> np.ndarray:
    """(R, C) arc length down each column of grid (R, C, 3), normalised to [0, 1]."""
    step = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    s = np.concatenate([np.zeros((1, grid.shape[1])), np.cumsum(step, axis=0)])
    return s / np.maximum(s[-1], 1e-12)


def _column_at(grid: np.ndarray, coords: np.ndarray, at: float, period: float | None = None) -> np.ndarray:
    """(R, 3) the grid (R, C, 3) interpolated between columns at coordinate `at`, the columns
    lying at increasing coords (C,); with a period the last column wraps to the first."""
    if period is not None:
        coords = np.append(coords, coords[0] + period)
        grid = np.concatenate([grid, grid[:, :1]], axis=1)
        at = coords[0] + (at - coords[0]) % period
    i = int(np.clip(np.searchsorted(coords, at, side="right") - 1, 0, len(coords) - 2))
    t = float(np.clip((at - coords[i]) / (coords[i + 1] - coords[i]), 0.0, 1.0))
    return (1 - t) * grid[:, i] + t * grid[:, i + 1]


def build_cape(anat: Anatomy, rng: np.random.Generator, rgb, budget: int) -> Part | None:
    """A cape from the shoulders down the back, chains hanging from J_Bip_C_UpperChest."""
    chains = int(rng.choice([2, 4, 6]))
    depth = int(rng.integers(3, 6))
    while chains * depth > budget and depth > 2:
        depth -= 1
    while chains * depth > budget and chains > 2:
        chains -= 2
    if chains * depth > budget:
        return None
    shoulder = anat.j("L_UpperArm")
    neck = anat.j("C_Neck")
    half = rng.uniform(0.75, 1.0) * shoulder[0]
    hem = anat.j("C_Hips")[1] - rng.uniform(-0.1, 1.0) * (anat.j("C_Hips")[1] - anat.j("L_LowerLeg")[1])
    cols = 25
    u = np.linspace(-1.0, 1.0, cols)
    top = neck[1] + (shoulder[1] + 0.03 - neck[1]) * np.abs(u) ** 1.5
    rows = max(4, int(np.ceil((top.max() - hem) / ROW_STEP)) + 1)
    t = np.linspace(0.0, 1.0, rows)[:, None]
    y = top[None, :] + t * (hem - top[None, :])
    x = u[None, :] * half * (1 + 0.25 * t)
    back = anat.trunk.back_at(y, x) - GAP  # +inf off the body, e.g. beside the legs
    finite = np.isfinite(back)
    deepest = np.where(finite, back, np.inf).min(axis=0)
    deepest = np.where(np.isfinite(deepest), deepest, back[finite].min())
    z = np.minimum.accumulate(np.where(finite, back, deepest[None, :]), axis=0) - 0.05 * t  # hangs, flaring out
    grid = np.stack([x, y, z], axis=-1)
    faces = grid_faces(rows, cols)
    chain_u = np.linspace(-1.0, 1.0, chains + 2)[1:-1] if chains > 2 else np.array([-0.5, 0.5])
    counts = {"L": 0, "R": 0}
    names = []
    for cu in chain_u:
        side = _side(cu)
        counts[side] += 1
        names.append(tuple(f"J_Sec_{side}_Cape{d + 1}_{counts[side]:02d}" for d in range(depth)))
    meridians = [_column_at(grid, u, float(cu)) for cu in chain_u]
    joints, weights, chains_out = _sheet_rig(grid, along_weights(u, chain_u), meridians, names, "J_Bip_C_UpperChest")
    return Part("cape", grid.reshape(-1, 3), faces, rgb, joints, weights, chains_out)


def build_sleeves(anat: Anatomy, rng: np.random.Generator, rgb, budget: int) -> Part | None:
    """Bell sleeves over both forearms, widening and sagging towards the cuff, each with one or
    two chains along its lower side hanging from J_Bip_{L,R}_LowerArm."""
    chains = int(rng.integers(1, 3))
    depth = int(rng.integers(2, 4))
    if 2 * chains * depth > budget:
        chains, depth = 1, 2
    if 2 * chains * depth > budget:
        return None
    start = rng.uniform(0.0, 0.4)
    cuff = rng.uniform(0.05, 0.09)
    sag = rng.uniform(0.3, 1.0)
    past = rng.uniform(0.0, 0.05)
    parts = []
    for side, sign in (("L", 1.0), ("R", -1.0)):
        elbow, wrist = anat.j(f"{side}_LowerArm"), anat.j(f"{side}_Hand")
        x0 = elbow[0] + start * (wrist[0] - elbow[0])
        x1 = wrist[0] + sign * past
        rows = max(4, int(np.ceil(abs(x1 - x0) / ROW_STEP)) + 1)
        xs = np.linspace(x0, x1, rows)
        t = np.linspace(0.0, 1.0, rows)
        base = anat.arm_radius(side, xs) + GAP
        radius = base + (cuff - base).clip(0) * t ** 1.5
        center = np.stack([xs, np.full(rows, elbow[1]), np.full(rows, elbow[2])], axis=1)
        drop = sag * (radius - base)  # the lower side hangs: the section stretches downwards
        center[:, 1] -= drop
        sides = 16
        a = np.linspace(0, 2 * np.pi, sides, endpoint=False)  # 0 = up, π = down, towards +z at π/2
        vy = np.cos(a)[None, :] * np.where(np.cos(a)[None, :] > 0, radius[:, None], (radius + drop)[:, None])
        vz = np.sin(a)[None, :] * radius[:, None]
        grid = np.stack([np.broadcast_to(xs[:, None], vy.shape), center[:, 1:2] + vy, center[:, 2:3] + vz], axis=-1)
        faces = grid_faces(rows, sides, wrap=True)
        chain_a = np.pi + (np.array([0.0]) if chains == 1 else np.array([-0.5, 0.5]))
        lower = np.clip(-np.cos(a), 0, 1) ** 0.7  # how much of each section column hangs
        blend = lower[None, :] * np.clip((t - 0.1) / (HANG_START - 0.1), 0, 1)[:, None]
        across = around_weights(a, np.sort(chain_a % (2 * np.pi)))
        names_all: list[str] = []
        weights = np.zeros((rows * sides, 1 + chains * depth))
        weights[:, 0] = (1 - blend).ravel()
        out_chains = []
        for c, ca in enumerate(np.sort(chain_a % (2 * np.pi))):
            k = int(np.argmin(np.abs(np.angle(np.exp(1j * (a - ca))))))
            meridian = grid[:, k]
            length = float(arc_length(meridian)[-1])
            params = HANG_START * length + chain_joint_params((1 - HANG_START) * length, depth)
            names = tuple(f"J_Sec_{side}_Sleeve{d + 1}_{c + 1:02d}" for d in range(depth))
            along = along_weights(np.repeat(t * length, sides), params)
            weights[:, 1 + c * depth:1 + (c + 1) * depth] = (blend * across[None, :, c]).reshape(-1, 1) * along
            names_all += list(names)
            out_chains.append(Chain(names, f"J_Bip_{side}_LowerArm", sample_polyline(meridian, params), "cloth"))
        weights /= weights.sum(axis=1, keepdims=True)
        parts.append(Part("sleeve", grid.reshape(-1, 3), faces, rgb, (f"J_Bip_{side}_LowerArm", *names_all),
                          weights, tuple(out_chains)))
    return merge_parts("sleeves", parts)


def _ellipsoid(center: np.ndarray, radii: np.ndarray, rows: int = 8, cols: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A UV ellipsoid: vertices (rows * cols, 3) and faces."""
    el = np.linspace(-np.pi / 2, np.pi / 2, rows)[:, None]
    az = np.linspace(0, 2 * np.pi, cols, endpoint=False)[None, :]
    unit = np.stack([np.cos(el) * np.sin(az), np.broadcast_to(np.sin(el), (rows, cols)), np.cos(el) * np.cos(az)], -1)
    return (center + unit * radii).reshape(-1, 3), grid_faces(rows, cols, wrap=True)


def build_ribbon(anat: Anatomy, rng: np.random.Generator, rgb, budget: int, back_free: bool = True) -> Part | None:
    """A bow at the back of the waist (hanging from J_Bip_C_Hips; only when `back_free`, i.e.
    no cape covers it) or at the chest (from J_Bip_C_UpperChest) with two tails, chains
    J_Sec_{L,R}_Ribbon{depth}_01."""
    depth = int(rng.integers(2, 5))
    depth = min(depth, budget // 2)
    if depth < 2:
        return None
    at_back = bool(rng.random() < 0.6) and back_free
    if at_back:
        y = anat.j("C_Hips")[1] + rng.uniform(0.4, 0.8) * (anat.j("C_Spine")[1] - anat.j("C_Hips")[1])
        parent, sign = "J_Bip_C_Hips", -1.0
        surface = anat.trunk.back_at
        length = rng.uniform(0.15, 0.4) * anat.height / 1.6
        size = rng.uniform(0.05, 0.08)
    else:
        y = anat.j("C_UpperChest")[1] + rng.uniform(0.0, 0.05)
        parent, sign = "J_Bip_C_UpperChest", 1.0
        surface = anat.trunk.front_at
        length = rng.uniform(0.07, 0.15)
        size = rng.uniform(0.025, 0.04)
    knot = np.array([0.0, y, float(surface(y, 0.0)) + sign * (GAP + 0.5 * size)])
    parts = []
    for k, (v, f) in enumerate([_ellipsoid(knot + [dx * 1.05 * size, 0.2 * size, sign * 0.2 * size],
                                           np.array([size, 0.6 * size, 0.25 * size])) for dx in (-1, 1)]
                               + [_ellipsoid(knot, np.array([0.3, 0.35, 0.3]) * size)]):
        parts.append(rigid_part("ribbon_bow", v, f, rgb, parent))
    steps = max(4, int(np.ceil(length / 0.01)) + 1)
    for side, dx in (("L", 1.0), ("R", -1.0)):
        t = np.linspace(0.0, 1.0, steps)
        spread = rng.uniform(0.15, 0.4)
        p = np.stack([dx * (0.2 * size + spread * length * t), knot[1] - length * t, np.full(steps, knot[2])], axis=1)
        body = surface(p[:, 1], p[:, 0])
        offset = np.where(np.isfinite(body), body + sign * (GAP + 0.004), p[:, 2])
        p[:, 2] = np.maximum.accumulate(offset * sign) * sign
        outward = np.tile([0.0, 0.0, sign], (steps, 1))
        width = np.full(steps, 0.35 * size) * (1 + 0.3 * t)
        vertices, faces = tube(p, outward, width, np.full(steps, 0.003), sides=6)
        s = arc_length(p)
        params = chain_joint_params(float(s[-1]), depth)
        names = tuple(f"J_Sec_{side}_Ribbon{d + 1}_01" for d in range(depth))
        parts.append(Part("ribbon_tail", vertices, faces, rgb, names, along_weights(np.repeat(s, 6), params),
                          (Chain(names, parent, sample_polyline(p, params), "cloth"),)))
    return merge_parts("ribbon", parts)

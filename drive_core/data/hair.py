"""Procedural hair: a cap over the skull plus strands, tails and braids, each strand a flattened
tube driven by one joint chain `J_Sec_Hair{depth}_{strand:02}` hanging from J_Bip_C_Head.

Kinds: cropped (cap only, no joints), bob (short front, side and back strands), long
(straight, to the back and chest), ponytail, twintails, braids.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from drive_core.data.anatomy import Anatomy
from drive_core.data.chains import (Chain, Part, along_weights, arc_length, chain_joint_params, grid_faces,
                                    merge_parts, resample, rigid_part, sample_polyline, smooth_polyline, tube)
from drive_core.data.envelope import azimuth
from drive_core.errors import DriveValueError

HAIR_KINDS = ("cropped", "bob", "long", "ponytail", "twintails", "braids")
HEAD = "J_Bip_C_Head"
CAP_GAP = 0.006  # metres between the skull and the cap
CLEARANCE = 0.012  # metres between hanging hair and the body
STEP = 0.01  # metres between strand centre-line samples
SETTLE_SLOPE = 0.5  # how fast hanging hair approaches the body it rests on


@dataclass(frozen=True)
class StrandSpec:
    """One strand: root at (elevation, azimuth) on the head, its length (metres), half-width
    and half-thickness at the root, joint count, how far its root stands off the cap (a tied
    tail), whether it is braided and whether a hair tie goes round it (near the root of a tail,
    near the end of a braid)."""

    elevation: float
    theta: float
    length: float
    width: float
    thickness: float
    joints: int
    lift: float = 0.0
    braid: bool = False
    tied: bool = False


@dataclass(frozen=True)
class Hairline:
    """Where the cap ends: elevations (radians, about the head centre) of the hairline at the
    forehead, above the ears and at the nape, blended by azimuth."""

    front: float
    side: float
    nape: float

    def elevation(self, theta: np.ndarray) -> np.ndarray:
        c = np.cos(theta)
        return self.front * np.maximum(c, 0) + self.side * (1 - np.abs(c)) + self.nape * np.maximum(-c, 0)

    def covers(self, anat: Anatomy, points: np.ndarray, margin: float = 0.08) -> np.ndarray:
        """(P,) bool: points (P, 3) that lie under the cap, `margin` radians above the hairline."""
        d = points - anat.head_center
        r = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        theta = azimuth(d[:, 0], d[:, 2])
        return np.arcsin(np.clip(d[:, 1] / r, -1, 1)) > self.elevation(theta) + margin


@dataclass(frozen=True)
class Hair:
    """part: the cap, strands and ties. hairline: where the cap ends (the scalp under it is hidden)."""

    part: Part
    hairline: Hairline


def _cap(anat: Anatomy, hairline: Hairline, rgb) -> Part:
    """The cap: the head field pushed out by CAP_GAP above the hairline."""
    theta = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    cut = hairline.elevation(theta)
    u = np.linspace(0.0, 1.0, 14)[:, None]
    elevation = cut[None, :] + u * (np.pi / 2 - 0.02 - cut[None, :])
    points = anat.head.point(elevation, np.broadcast_to(theta, elevation.shape), CAP_GAP).reshape(-1, 3)
    return rigid_part("hair_cap", points, grid_faces(14, 48, wrap=True), rgb, HEAD)


def _outside_head(anat: Anatomy, points: np.ndarray, clearance: float) -> np.ndarray:
    """points (M, 3) pushed radially out of the head field plus `clearance`."""
    d = points - anat.head_center
    r = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    elevation = np.arcsin(np.clip(d[:, 1] / r, -1, 1))
    minimum = anat.head.at(elevation, azimuth(d[:, 0], d[:, 2])) + clearance
    return anat.head_center + d * np.maximum(1.0, minimum / r)[:, None]


def _hang(anat: Anatomy, start: np.ndarray, length: float, back: bool, half_width: float,
          clearance: float) -> np.ndarray:
    """(M, 3) a vertical drop of `length` from `start` (3,) kept outside the head, below the
    chin outside the body (behind it when `back`, else in front) and inside the arms."""
    n = max(2, int(np.ceil(length / STEP)) + 1)
    y = start[1] - np.linspace(0, length, n)
    points = _outside_head(anat, np.stack([np.full(n, start[0]), y, np.full(n, start[2])], axis=1), clearance)
    x, z = points[:, 0], points[:, 2]
    limit = anat.arm_clear_x - CLEARANCE - half_width
    below = points[:, 1] < anat.chin_y
    x = np.where(below, np.clip(x, -limit, limit), x)
    sign = -1.0 if back else 1.0
    surface = anat.trunk.back_at(points[:, 1], x) if back else anat.trunk.front_at(points[:, 1], x)
    rest = np.where(below & np.isfinite(surface), surface + sign * (CLEARANCE + half_width), z)
    z = z.copy()
    for i in range(1, n):  # settle onto the body at most SETTLE_SLOPE metres per metre, never into it
        toward = np.clip(rest[i], z[i - 1] - SETTLE_SLOPE * STEP, z[i - 1] + SETTLE_SLOPE * STEP)
        z[i] = min(toward, rest[i]) if back else max(toward, rest[i])
    return np.stack([x, points[:, 1], z], axis=1)


def strand_centerline(anat: Anatomy, spec: StrandSpec) -> np.ndarray:
    """(M, 3) centre line of a strand, evenly resampled every STEP metres: over the head's
    surface down to its widest point (or, for a tied tail, straight out by `lift`), then hanging."""
    offset = CAP_GAP + spec.thickness + 0.002
    if spec.lift > 0:
        path = anat.head.point(np.full(2, spec.elevation), np.full(2, spec.theta),
                               np.array([CAP_GAP, offset + spec.lift]))
    else:
        elevations = np.arange(spec.elevation, min(-0.05, spec.elevation - 0.01), -0.03)
        path = anat.head.point(elevations, np.full(len(elevations), spec.theta), offset)
    s = arc_length(path)
    if s[-1] >= spec.length:
        path = path[:np.searchsorted(s, spec.length) + 1]
    else:
        back = np.cos(spec.theta) < 0.2
        drop = _hang(anat, path[-1], spec.length - s[-1], back, spec.width, offset)
        path = np.concatenate([path, drop[1:]])
    path = smooth_polyline(resample(path, max(4, int(np.ceil(spec.length / STEP)) + 1)), 3)
    return resample(_outside_head(anat, path, CAP_GAP + 0.5 * spec.thickness), len(path))


def strand_part(anat: Anatomy, spec: StrandSpec, number: int, rgb, tie_rgb) -> Part:
    """A strand's tube (and tie), its chain J_Sec_Hair{depth}_{number:02} and weights along it."""
    center = strand_centerline(anat, spec)
    s = arc_length(center)
    t = s / s[-1]
    outward = center - anat.head_center
    outward[:, 1] *= 0.3
    if spec.braid:
        lobes = 0.75 + 0.25 * np.abs(np.sin(np.pi * s / (1.6 * spec.width)))
        width = spec.width * lobes * (1 - 0.5 * t ** 3)
        thickness = spec.thickness * lobes * (1 - 0.5 * t ** 3)
    else:
        width = spec.width * (1 - 0.85 * t ** 1.5)
        thickness = spec.thickness * (1 - 0.6 * t)
    vertices, faces = tube(center, outward, width, thickness, sides=6)
    params = chain_joint_params(float(s[-1]), spec.joints)
    names = tuple(f"J_Sec_Hair{d + 1}_{number:02d}" for d in range(spec.joints))
    chain = Chain(names, HEAD, sample_polyline(center, params), "hair")
    part = Part("hair_strand", vertices, faces, rgb, names, along_weights(np.repeat(s, 6), params), (chain,))
    if not spec.tied:
        return part
    at = min(int(np.searchsorted(s, 0.85 * s[-1] if spec.braid else 0.03)), len(center) - 2)
    r = np.full(2, 1.1 * max(width[at], thickness[at]))
    ring, ring_faces = tube(center[at:at + 2], outward[at:at + 2], r, r, sides=10)
    tie = Part("hair_tie", ring, ring_faces, tie_rgb, names, along_weights(np.repeat(s[at:at + 2], 10), params))
    return merge_parts("hair_strand", [part, tie])


def _fit(specs: list[StrandSpec], budget: int) -> list[StrandSpec]:
    """Shorten chains (never below 2 joints), then drop strands, until the joints fit `budget`."""
    specs = list(specs)
    while specs and sum(s.joints for s in specs) > budget:
        longest = max(range(len(specs)), key=lambda i: specs[i].joints)
        if specs[longest].joints > 2:
            specs[longest] = replace(specs[longest], joints=specs[longest].joints - 1)
        else:
            specs.pop()
    return specs


def _fan(rng, count: int, lo: float, hi: float, elevation: tuple[float, float], length: tuple[float, float],
         joints: tuple[int, int], radius: float, coverage: float = 1.5) -> list[StrandSpec]:
    """`count` strands spread evenly (with jitter) over azimuths [lo, hi] radians."""
    theta = np.linspace(lo, hi, count + 2)[1:-1] if count > 1 else np.array([(lo + hi) / 2])
    spacing = (hi - lo) / max(count, 1)
    theta = theta + rng.uniform(-0.15, 0.15, count) * spacing
    width = coverage * 0.5 * radius * spacing
    return [StrandSpec(float(rng.uniform(*elevation)), float(th % (2 * np.pi)), float(rng.uniform(*length)),
                       float(width * rng.uniform(0.85, 1.15)), float(rng.uniform(0.006, 0.011)),
                       int(rng.integers(joints[0], joints[1] + 1))) for th in theta]


def _bangs(rng, radius: float) -> list[StrandSpec]:
    """Front strands from near the crown to the brows or the eyes."""
    count = int(rng.integers(3, 8))
    fan = _fan(rng, count, -0.9, 0.9, (0.95, 1.2), (0.0, 0.0), (2, 3), radius, 1.7)
    return [replace(s, length=radius * (s.elevation - float(rng.uniform(0.1, 0.4)))) for s in fan]


def _sides(rng, radius: float, length: tuple[float, float], joints: tuple[int, int]) -> list[StrandSpec]:
    per_side = int(rng.integers(1, 3))
    out = []
    for sign in (1, -1):
        fan = _fan(rng, per_side, 1.15, 1.75, (0.55, 0.85), length, joints, radius, 1.6)
        out += [replace(s, theta=float((sign * s.theta) % (2 * np.pi))) for s in fan]
    return out


def _back(rng, radius: float, length: tuple[float, float], joints: tuple[int, int]) -> list[StrandSpec]:
    count = int(rng.integers(5, 10))
    return _fan(rng, count, 0.62 * np.pi, 1.38 * np.pi, (0.7, 1.0), length, joints, radius, 1.8)


def _tails(rng, anat: Anatomy, thetas: list[float], elevation: float, braid: bool) -> list[StrandSpec]:
    """Tied tails (or braids, thinner and close to the head) rooted at `elevation`, azimuths thetas."""
    length = float(rng.uniform(0.3, 0.7)) * anat.height / 1.6
    width = float(rng.uniform(0.025, 0.04)) * (0.7 if braid else 1.0)
    joints = int(rng.integers(4, 7))
    return [StrandSpec(elevation, th % (2 * np.pi), length, width, 0.8 * width, joints,
                       lift=0.0 if braid else 0.025, braid=braid, tied=True) for th in thetas]


def build_hair(anat: Anatomy, kind: str, rng: np.random.Generator, rgb: np.ndarray, tie_rgb: np.ndarray,
               budget: int) -> Hair:
    """The hair of `kind` (HAIR_KINDS) in colour rgb (3,) with ties in tie_rgb (3,), with at
    most `budget` joints (chains are shortened, then strands dropped)."""
    if kind not in HAIR_KINDS:
        raise DriveValueError(f"unknown hair kind {kind!r}: use one of {', '.join(HAIR_KINDS)}")
    radius = float(anat.head.at(0.5, 0.0))
    scale = anat.height / 1.6
    nape = {"cropped": -0.6, "bob": -0.5, "long": -0.5}.get(kind, -0.75)
    hairline = Hairline(float(rng.uniform(0.35, 0.55)), float(rng.uniform(-0.25, 0.05)), nape)
    specs: list[StrandSpec] = []
    if kind == "bob":
        specs = (_bangs(rng, radius) + _sides(rng, radius, (0.14, 0.2), (2, 3))
                 + _back(rng, radius, (0.15, 0.22), (2, 3)))
    elif kind == "long":
        specs = (_bangs(rng, radius) + _sides(rng, radius, (0.3, 0.45), (3, 5))
                 + _back(rng, radius, (0.4 * scale, 0.8 * scale), (3, 6)))
    elif kind == "ponytail":
        specs = _tails(rng, anat, [np.pi], float(rng.uniform(0.2, 0.8)), braid=False) + _bangs(rng, radius)
    elif kind == "twintails":
        spread = float(rng.uniform(0.55, 0.85))
        specs = (_tails(rng, anat, [np.pi - spread, np.pi + spread], float(rng.uniform(0.5, 0.9)), braid=False)
                 + _bangs(rng, radius))
    elif kind == "braids":
        thetas = [np.pi] if rng.random() < 0.4 else [np.pi - 0.6, np.pi + 0.6]
        specs = (_tails(rng, anat, thetas, float(rng.uniform(-0.2, 0.1)), braid=True) + _bangs(rng, radius)
                 + _sides(rng, radius, (0.12, 0.18), (2, 2)))
    specs = _fit(specs, budget)
    shade = rng.uniform(0.93, 1.05, len(specs))
    parts = [_cap(anat, hairline, rgb)]
    parts += [strand_part(anat, spec, i + 1, np.clip(rgb * v, 0, 1), tie_rgb)
              for i, (spec, v) in enumerate(zip(specs, shade))]
    return Hair(merge_parts(f"hair_{kind}", parts), hairline)

"""Procedural rigged characters for training the rigger (the AnimeRig stand-in we can make).

A character is a MakeHuman body (anime proportions, clean T-pose, metres, +Y up, facing +Z,
feet at y=0) with hair, clothing and accessories built as geometry driven by VRoid-named joint
chains, coloured from a random palette, posed as a whole into a random rest pose between the
T-pose and an A-pose (drive_core.data.rest_pose) and converted to Gaussians through the mesh
path, so every splat inherits exact skin weights from its triangle; augmentations then make the
splats look generated. The same seed gives the same bytes.

    from drive_core.data.synthetic import generate_character, preview_image
    character = generate_character(7)
    image = preview_image(character)          # (256, 512, 3) uint8: front | left, skeleton drawn
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from drive_core.data import augment as aug
from drive_core.data.accessories import EAR_KINDS, TAIL_KINDS, build_ears, build_tail
from drive_core.data.anatomy import Anatomy
from drive_core.data.body import Body, BodyShape, build_body
from drive_core.data.chains import Part
from drive_core.data.clothing import SKIRT_KINDS, build_cape, build_ribbon, build_skirt, build_sleeves
from drive_core.data.hair import HAIR_KINDS, Hairline, build_hair
from drive_core.data.palette import Outfit, Palette, body_face_colors, random_palette
from drive_core.data.proportions import CHIBI_SPANS, Proportions, deform_character, draw_proportions
from drive_core.data.rest_pose import RestPose, pose_character
from drive_core.errors import DriveValueError
from drive_core.gaussians import Gaussians
from drive_core.rig import SkinWeights
from drive_core.skeleton import BODY_JOINTS, BODY_PARENTS, CORE_BODY_JOINTS, GROUPS, Skeleton
from drive_core.data.sample import CharacterSample
from drive_core.io.mesh import mesh_to_gaussians
from drive_core.render.offscreen import render_images, to_uint8
from drive_core.render.overlay import draw_skeleton
from drive_core.render.views import canonical_cameras

#: Bumped whenever the same seed stops giving the same character (2: random rest poses; 3: arms
#: down to the sides, bent knees, realistic to chibi heads), so a
#: dataset build does not resume with a different generator (drive_core.data.dataset).
GENERATOR_VERSION = 3
LOWER_KINDS = ("pants", "shorts") + SKIRT_KINDS
EXTRA_KINDS = ("cape", "sleeves", "ribbon")
#: joints kept free for each later part while the hair is built (hair would take them all)
_RESERVE = {"skirt": 40, "cape": 12, "sleeves": 8, "ribbon": 6, "ears": 6, "tail": 6}

Span = tuple[float, float]


@dataclass(frozen=True)
class SyntheticConfig:
    """What characters are drawn from. Spans are (lo, hi) for a uniform draw; kinds are drawn
    uniformly from their tuple (give one kind to force it); extras are probabilities.

    height: metres, feet to the top of the head. gender .. waist: BodyShape fields (gender 0
    female .. 1 male; head, legs, eyes: weights of the anime proportion targets).
    max_secondary_joints: chains are shortened or dropped to stay within it.
    chibi: probability of super-deformed proportions (drive_core.data.proportions), drawn
    within chibi_spans; 0 draws nothing, so characters are those of a config without it.
    arm_drop, elbow_bend, leg_spread, knee_bend: degrees of the rest pose
    (drive_core.data.rest_pose.RestPose); give (0, 0) for all four to keep the T-pose.
    """

    height: Span = (1.45, 1.85)
    gender: Span = (0.0, 1.0)
    age: Span = (0.3, 0.55)
    muscle: Span = (0.3, 0.7)
    weight: Span = (0.25, 0.7)
    proportions: Span = (0.5, 1.0)
    head: Span = (0.0, 2.6)
    legs: Span = (0.0, 1.4)
    eyes: Span = (0.3, 2.0)
    neck: Span = (0.3, 1.0)
    waist: Span = (0.0, 0.8)
    arm_drop: Span = (0.0, 80.0)
    elbow_bend: Span = (0.0, 25.0)
    leg_spread: Span = (-3.0, 6.0)
    knee_bend: Span = (0.0, 10.0)
    hair_kinds: tuple[str, ...] = HAIR_KINDS
    lower_kinds: tuple[str, ...] = LOWER_KINDS
    ear_kinds: tuple[str, ...] = EAR_KINDS
    tail_kinds: tuple[str, ...] = TAIL_KINDS
    cape: float = 0.15
    sleeves: float = 0.2
    ribbon: float = 0.25
    ears: float = 0.15
    tail: float = 0.15
    max_secondary_joints: int = 120
    chibi: float = 0.0
    chibi_spans: tuple = CHIBI_SPANS
    augment: aug.AugmentConfig = field(default_factory=aug.AugmentConfig)

    def __post_init__(self):
        for name, known in (("hair_kinds", HAIR_KINDS), ("lower_kinds", LOWER_KINDS), ("ear_kinds", EAR_KINDS),
                            ("tail_kinds", TAIL_KINDS)):
            kinds = getattr(self, name)
            if not kinds or set(kinds) - set(known):
                raise DriveValueError(f"SyntheticConfig.{name} must be a non-empty subset of {', '.join(known)}")
        for name in ("cape", "sleeves", "ribbon", "ears", "tail", "chibi"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise DriveValueError(f"SyntheticConfig.{name} is a probability, got {getattr(self, name)}")
        if self.max_secondary_joints < 0:
            raise DriveValueError("SyntheticConfig.max_secondary_joints must be >= 0")
        for name, limit in (("arm_drop", 80.0), ("elbow_bend", 90.0), ("leg_spread", 30.0), ("knee_bend", 45.0)):
            lo, hi = getattr(self, name)
            if not -limit <= lo <= hi <= limit:
                raise DriveValueError(f"SyntheticConfig.{name} must be a span (lo <= hi) within ±{limit:g} degrees, "
                                      f"got {getattr(self, name)}")


#: Every character kept in its T-pose: generator version 1's characters (equal to float rounding:
#: one splat of 60,000 moved in three characters checked), which the shipped models were trained on.
T_POSE = SyntheticConfig(arm_drop=(0.0, 0.0), elbow_bend=(0.0, 0.0), leg_spread=(0.0, 0.0), knee_bend=(0.0, 0.0),
                         head=(1.0, 2.2), legs=(0.3, 1.3), eyes=(0.8, 2.0))
#: Every character super-deformed (big head, short thick body), in a random rest pose.
CHIBI = SyntheticConfig(chibi=1.0)


@dataclass(frozen=True)
class SyntheticCharacter:
    """A rigged synthetic character in its rest pose, metres, +Y up, facing +Z, feet at y=0.

    gaussians: N splats. skeleton: BODY_JOINTS first (in that order), then the secondary chains.
    skin: top-4 weights over gaussians.means (rows sum to 1). floaters: (N,) bool, splats that
    are floaters (weighted to their nearest body joint). mesh_vertices: (V, 3) float32,
    mesh_faces: (F, 3) int64, mesh_skin: top-4 weights over mesh_vertices (the ground truth the
    splats were given). description: what was drawn (see generate_character).
    """

    gaussians: Gaussians
    skeleton: Skeleton
    skin: SkinWeights
    floaters: np.ndarray
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    mesh_skin: SkinWeights
    description: dict


def _draw_shape(rng: np.random.Generator, c: SyntheticConfig) -> BodyShape:
    def u(span: Span) -> float:
        return aug.draw(rng, span)

    ethnicity = rng.dirichlet(np.ones(3))
    return BodyShape(gender=u(c.gender), age=u(c.age), muscle=u(c.muscle), weight=u(c.weight), height=0.5,
                     proportions=u(c.proportions), ethnicity=tuple(float(e) for e in ethnicity), head=u(c.head),
                     legs=u(c.legs), eyes=u(c.eyes), neck=u(c.neck), waist=u(c.waist))


def _draw_rest_pose(rng: np.random.Generator, c: SyntheticConfig) -> RestPose:
    return RestPose(arm_drop=aug.draw(rng, c.arm_drop), elbow_bend=aug.draw(rng, c.elbow_bend),
                    leg_spread=aug.draw(rng, c.leg_spread), knee_bend=aug.draw(rng, c.knee_bend))


def _scaled(body: Body, height: float) -> Body:
    s = height / float(body.vertices[:, 1].max())
    return dataclasses.replace(body, vertices=body.vertices * s, joints=body.joints * s)


def _draw_outfit(rng: np.random.Generator, lower: str, sleeves: bool) -> Outfit:
    """Body coverage: under a skirt or dress only briefs; under a coat trousers or shorts."""
    skirted = lower in SKIRT_KINDS and lower != "coat"
    bottom = {"pants": rng.uniform(0.85, 1.0), "shorts": rng.uniform(0.15, 0.4),
              "coat": rng.uniform(0.3, 1.0)}.get(lower, 0.08)
    legwear = 1.0 if rng.random() < 0.4 else rng.uniform(0.25 if skirted else 0.6, 0.75)
    return Outfit(sleeve=1.0 if lower == "coat" or sleeves else float(rng.choice([0.0, 0.25, 0.5, 1.0])),
                  bottom=float(bottom), legwear=float(legwear), shoes=float(rng.uniform(0.7, 0.97)),
                  neckline=float(rng.uniform(0.0, 0.08)), top_is_bottom=lower == "dress")


def _build_parts(anat: Anatomy, rng: np.random.Generator, c: SyntheticConfig, palette: Palette,
                 plan: dict) -> tuple[list[Part], Hairline]:
    """Hair, clothing and accessories of `plan` within c.max_secondary_joints, and the hairline."""
    wanted = [k for k in ("skirt", "cape", "sleeves", "ribbon", "ears", "tail") if plan[k]]
    reserve = np.cumsum([_RESERVE[k] for k in wanted][::-1])[::-1].tolist() + [0]  # joints kept for later parts
    left = c.max_secondary_joints
    hair = build_hair(anat, plan["hair"], rng, palette.hair, palette.accent, max(0, left - reserve[0]))
    parts = [hair.part]
    left -= hair.part.joint_count
    for i, key in enumerate(wanted):
        budget = max(0, left - reserve[i + 1])
        if key == "skirt":
            rgb = palette.top if plan["lower"] in ("dress", "coat") else palette.bottom
            part = build_skirt(anat, plan["lower"], rng, rgb, budget)
        elif key == "cape":
            part = build_cape(anat, rng, palette.accent, budget)
        elif key == "sleeves":
            part = build_sleeves(anat, rng, palette.top, budget)
        elif key == "ribbon":
            part = build_ribbon(anat, rng, palette.accent, budget, back_free=not plan["cape"])
        elif key == "ears":
            inner = np.clip(palette.skin * [1.0, 0.8, 0.85], 0, 1)
            part = build_ears(anat, plan["ears"], rng, palette.hair, inner, budget)
        else:
            part = build_tail(anat, plan["tail"], rng, palette.hair, np.clip(palette.hair + 0.5, 0, 1), budget)
        if part is not None:
            parts.append(part)
            left -= part.joint_count
    return parts, hair.hairline


def _scalp(body: Body, anat: Anatomy, hairline: Hairline) -> np.ndarray:
    """(F,) bool: body faces under the hair cap (generated Gaussians have no hidden surfaces)."""
    head = body.face_joint == CORE_BODY_JOINTS.index("J_Bip_C_Head")
    centroid = body.vertices[body.faces].mean(axis=1).astype(np.float64)
    return head & ~body.eye_faces & hairline.covers(anat, centroid)


def _skeleton(body: Body, parts: list[Part]) -> Skeleton:
    names = list(BODY_JOINTS)
    parents = list(BODY_PARENTS)
    positions = [body.joints]
    groups = ["body"] * len(BODY_JOINTS)
    for part in parts:
        for chain in part.chains:
            for k, name in enumerate(chain.names):
                parents.append(names.index(chain.parent) if k == 0 else len(names) - 1)
                names.append(name)
                groups.append(chain.group)
            positions.append(chain.positions)
    return Skeleton(tuple(names), np.array(parents, dtype=np.int32), np.concatenate(positions), tuple(groups))


def _top4(dense: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) int32 indices and (N, 4) float32 renormalised weights of the 4 largest entries
    of each row of dense (N, J), largest first."""
    top = np.argpartition(-dense, 3, axis=1)[:, :4]
    vals = np.take_along_axis(dense, top, axis=1)
    order = np.argsort(-vals, axis=1, kind="stable")
    top, vals = np.take_along_axis(top, order, axis=1), np.take_along_axis(vals, order, axis=1)
    return top.astype(np.int32), (vals / vals.sum(axis=1, keepdims=True)).astype(np.float32)


def _assemble(body: Body, body_rgb: np.ndarray, keep: np.ndarray, parts: list[Part], skeleton: Skeleton):
    """One mesh of the body faces where keep (F_body,) is set and the parts: vertices (V, 3),
    faces (F, 3), face colours (F, 3), dense weights (V, J)."""
    index = {n: i for i, n in enumerate(skeleton.names)}
    vertices = [body.vertices] + [p.vertices for p in parts]
    offsets = np.cumsum([0] + [len(v) for v in vertices])
    weights = np.zeros((offsets[-1], len(skeleton)), dtype=np.float32)
    weights[: len(body.vertices), : len(CORE_BODY_JOINTS)] = body.weights
    for part, start in zip(parts, offsets[1:]):
        weights[start:start + len(part.vertices), [index[j] for j in part.joints]] = part.weights
    faces = np.concatenate([body.faces[keep]] + [p.faces + o for p, o in zip(parts, offsets[1:])])
    rgb = np.concatenate([body_rgb[keep]] + [p.face_rgb for p in parts])
    return np.concatenate(vertices).astype(np.float32), faces, rgb, weights


def _splats(vertices: np.ndarray, faces: np.ndarray, rgb: np.ndarray, vertex_weights: np.ndarray,
            body_joints: np.ndarray, n_splats: int, surface: np.random.Generator, noise: np.random.Generator,
            config: aug.AugmentConfig) -> tuple[Gaussians, SkinWeights, np.ndarray]:
    """The mesh (vertices (V, 3), faces (F, 3), face colours rgb (F, 3), weights (V, J)) as
    n_splats augmented Gaussians with their top-4 weights (interpolated from the triangle each
    splat lies on; a floater takes the nearest of body_joints (22, 3)) and the floater mask (N,)."""
    import trimesh


    n_surface, n_float = aug.surface_budget(n_splats, aug.draw(noise, config.floaters))
    colors = np.concatenate([np.round(rgb * 255), np.full((len(rgb), 1), 255)], axis=1).astype(np.uint8)
    mesh = trimesh.Trimesh(vertices, faces, face_colors=colors, process=False)
    sampled = mesh_to_gaussians(mesh, aug.oversample(n_surface), surface)
    holes = int(noise.integers(config.patches[0], config.patches[1] + 1))
    radius = aug.draw(noise, config.patch_radius)
    keep = aug.keep_after_patches(sampled.gaussians.means, n_surface, holes, radius, noise)
    corners = faces[sampled.face_index[keep]]
    bary = sampled.barycentric[keep]
    index, weight = _top4(sum(bary[:, k, None] * vertex_weights[corners[:, k]] for k in range(3)))
    clean = sampled.gaussians.subset(keep)
    sets, indices, weights = [aug.roughen(clean, noise, config)], [index], [weight]
    if n_float:
        floaters = aug.floaters(clean, n_float, aug.draw(noise, config.floater_spread), noise)
        sets.append(floaters)
        nearest = np.zeros((n_float, 4), dtype=np.int32)
        nearest[:, 0] = aug.nearest_joint(floaters.means, body_joints)
        indices.append(nearest)
        weights.append(np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (n_float, 1)))
    order = noise.permutation(n_splats)
    gaussians = Gaussians.concat(sets).subset(order)
    is_floater = np.concatenate([np.zeros(n_surface, dtype=bool), np.ones(n_float, dtype=bool)])[order]
    return gaussians, SkinWeights(gaussians.means, np.concatenate(indices)[order], np.concatenate(weights)[order]), \
        is_floater


def generate_character(seed: int, n_splats: int = 30_000, config: SyntheticConfig | None = None) -> SyntheticCharacter:
    """A random rigged character with `n_splats` Gaussians. The same (seed, n_splats, config)
    gives the same bytes.

    description holds: "hair" (a HAIR_KINDS entry), "lower" (LOWER_KINDS), "extras" (list of
    EXTRA_KINDS), "ears" / "tail" (a kind or None), "secondary_joints" ({group: count} for
    hair, cloth, accessory), "height" (metres), "shape" (the BodyShape fields), "rest_pose" (the
    RestPose fields, degrees), "chibi" (the drive_core.data.proportions.Proportions fields, all 1 for
    none) and "floaters".
    """
    if int(n_splats) < 1:
        raise DriveValueError(f"n_splats must be at least 1, got {n_splats}")
    if int(seed) < 0:
        raise DriveValueError(f"seed must be a non-negative integer, got {seed}")
    c = config or SyntheticConfig()
    design, surface, noise = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(3))
    shape = _draw_shape(design, c)
    height = aug.draw(design, c.height)
    body = _scaled(build_body(shape), height)
    anat = Anatomy.of(body)
    palette = random_palette(design)
    plan = {"hair": str(design.choice(c.hair_kinds)), "lower": str(design.choice(c.lower_kinds))}
    plan["skirt"] = plan["lower"] in SKIRT_KINDS
    for extra in EXTRA_KINDS:
        plan[extra] = bool(design.random() < getattr(c, extra))
    plan["ears"] = str(design.choice(c.ear_kinds)) if design.random() < c.ears else None
    plan["tail"] = str(design.choice(c.tail_kinds)) if design.random() < c.tail else None
    outfit = _draw_outfit(design, plan["lower"], plan["sleeves"])
    parts, hairline = _build_parts(anat, design, c, palette, plan)
    skeleton = _skeleton(body, parts)
    vertices, faces, rgb, vertex_weights = _assemble(body, body_face_colors(body, outfit, palette),
                                                     ~_scalp(body, anat, hairline), parts, skeleton)
    pose = _draw_rest_pose(design, c)
    proportions = Proportions()
    if c.chibi > 0 and design.random() < c.chibi:  # drawn last: without chibi the same draws as before
        proportions = draw_proportions(design, c.chibi_spans)
        vertices, skeleton = deform_character(vertices, vertex_weights, skeleton, proportions)
    vertices, skeleton = pose_character(vertices, vertex_weights, skeleton, pose)

    gaussians, skin, is_floater = _splats(vertices, faces, rgb, vertex_weights,
                                          skeleton.positions[: len(CORE_BODY_JOINTS)], int(n_splats), surface, noise,
                                          c.augment)
    mesh_index, mesh_weight = _top4(vertex_weights)

    counts = {g: int(np.sum(skeleton.group_mask(g))) for g in GROUPS if g != "body"}
    description = {
        "hair": plan["hair"], "lower": plan["lower"], "extras": [e for e in EXTRA_KINDS if plan[e]],
        "ears": plan["ears"], "tail": plan["tail"], "secondary_joints": counts, "height": height,
        "shape": dataclasses.asdict(shape), "rest_pose": dataclasses.asdict(pose),
        "chibi": dataclasses.asdict(proportions), "floaters": int(is_floater.sum()),
    }
    return SyntheticCharacter(gaussians, skeleton, skin, is_floater, vertices, faces,
                              SkinWeights(vertices, mesh_index, mesh_weight), description)


def preview_image(character: SyntheticCharacter, size: int = 256) -> np.ndarray:
    """(size, 2 * size, 3) uint8: the front and left canonical views on white with the skeleton
    drawn over them (drive_core.render.overlay)."""

    frame = character.gaussians.canonical_frame()
    canonical = character.gaussians.transformed(frame.matrix)
    skeleton = character.skeleton.transformed(frame.matrix)
    cameras = canonical_cameras(size, size)
    views = [cameras["front"], cameras["left"]]
    images = render_images(canonical, views, background=(1.0, 1.0, 1.0, 1.0))
    return np.concatenate([draw_skeleton(to_uint8(img), cam, skeleton, max(1.5, size / 160))
                           for cam, img in zip(views, images)], axis=1)


def synthetic_sample(seed: int, n_splats: int = 30_000, config: SyntheticConfig | None = None):
    """generate_character as a dataset CharacterSample (drive_core.data.sample)."""

    character = generate_character(seed, n_splats, config)
    description = {"source": "synthetic", "seed": int(seed), **character.description}
    return CharacterSample(character.gaussians, character.skeleton, character.skin, description)

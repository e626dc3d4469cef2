"""Random colour palettes for synthetic characters and the colouring of the body by outfit."""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from drive_core.data.body import Body
from drive_core.skeleton import BODY_JOINTS

SKIN_TONES = ((0.99, 0.89, 0.82), (0.96, 0.80, 0.69), (0.91, 0.72, 0.58), (0.78, 0.57, 0.42), (0.55, 0.38, 0.26))
HAIR_COLOURS = ((0.08, 0.07, 0.08), (0.30, 0.18, 0.10), (0.55, 0.35, 0.18), (0.93, 0.82, 0.50), (0.85, 0.85, 0.90),
                (0.95, 0.60, 0.75), (0.35, 0.50, 0.90), (0.55, 0.35, 0.75), (0.75, 0.15, 0.15), (0.35, 0.70, 0.45),
                (0.95, 0.55, 0.20), (0.20, 0.25, 0.45))
EYE_COLOURS = ((0.15, 0.35, 0.80), (0.35, 0.20, 0.10), (0.20, 0.60, 0.30), (0.75, 0.15, 0.20), (0.55, 0.25, 0.75),
               (0.90, 0.65, 0.15))


@dataclass(frozen=True)
class Palette:
    """(3,) float64 RGB in [0, 1] for each part of a character."""

    skin: np.ndarray
    hair: np.ndarray
    eyes: np.ndarray
    top: np.ndarray
    bottom: np.ndarray
    legwear: np.ndarray
    shoes: np.ndarray
    accent: np.ndarray


def _jitter(rng: np.random.Generator, rgb, amount: float) -> np.ndarray:
    return np.clip(np.asarray(rgb, dtype=np.float64) + rng.normal(0.0, amount, 3), 0.0, 1.0)


def _cloth(rng: np.random.Generator) -> np.ndarray:
    """A garment colour: any hue, mostly moderate saturation, sometimes near white or black."""
    kind = rng.random()
    if kind < 0.15:
        return _jitter(rng, np.full(3, rng.uniform(0.85, 0.97)), 0.02)
    if kind < 0.3:
        return _jitter(rng, np.full(3, rng.uniform(0.08, 0.2)), 0.02)
    return np.array(colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.3, 0.85), rng.uniform(0.35, 0.95)))


def random_palette(rng: np.random.Generator) -> Palette:
    return Palette(
        skin=_jitter(rng, SKIN_TONES[rng.integers(len(SKIN_TONES))], 0.02),
        hair=_jitter(rng, HAIR_COLOURS[rng.integers(len(HAIR_COLOURS))], 0.04),
        eyes=_jitter(rng, EYE_COLOURS[rng.integers(len(EYE_COLOURS))], 0.04),
        top=_cloth(rng), bottom=_cloth(rng), legwear=_cloth(rng) * 0.6,
        shoes=_cloth(rng) * rng.uniform(0.4, 1.0), accent=_cloth(rng),
    )


@dataclass(frozen=True)
class Outfit:
    """How far garments cover the body, as fractions along the limbs.

    sleeve: of the arm from the shoulder to the wrist covered by the top (0 sleeveless, 1 long).
    bottom: of the leg from the hip to the ankle covered by shorts or trousers.
    legwear: where stockings or socks start (1: none). shoes: where shoes start (0.95 shoes,
    about 0.75 boots). neckline: metres the top's front neckline dips. top_is_bottom: one garment
    (dress, coat) in the top's colour down to its hem.
    """

    sleeve: float
    bottom: float
    legwear: float
    shoes: float
    neckline: float
    top_is_bottom: bool = False


def body_face_colors(body: Body, outfit: Outfit, palette: Palette) -> np.ndarray:
    """(F, 3) float64 colour of each body face under `outfit`."""
    index = {n: i for i, n in enumerate(BODY_JOINTS)}
    centroid = body.vertices[body.faces].mean(axis=1).astype(np.float64)

    def moved_by(*names: str) -> np.ndarray:
        return np.isin(body.face_joint, [index[n] for n in names])

    x, y, z = centroid.T
    rgb = np.tile(palette.skin, (len(centroid), 1))

    j = body.joints
    waist = j[index["J_Bip_C_Hips"], 1] + 0.5 * (j[index["J_Bip_C_Spine"], 1] - j[index["J_Bip_C_Hips"], 1])
    torso = moved_by("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Chest", "J_Bip_C_UpperChest", "J_Bip_L_Shoulder",
                     "J_Bip_R_Shoulder")
    neck_base = j[index["J_Bip_C_Neck"], 1]
    neckline = (z > 0) & (y > neck_base - outfit.neckline * np.clip(1 - np.abs(x) / 0.09, 0, 1))
    rgb[torso & (y > waist) & ~neckline] = palette.top

    arm = moved_by(*(f"J_Bip_{s}_{n}" for s in "LR" for n in ("UpperArm", "LowerArm", "Hand")))
    shoulder_x = abs(j[index["J_Bip_L_UpperArm"], 0])
    wrist_x = abs(j[index["J_Bip_L_Hand"], 0])
    along_arm = (np.abs(x) - shoulder_x) / (wrist_x - shoulder_x)
    rgb[arm & (along_arm < outfit.sleeve)] = palette.top

    hip_y = j[index["J_Bip_L_UpperLeg"], 1]
    ankle_y = j[index["J_Bip_L_Foot"], 1]
    along_leg = (hip_y - y) / (hip_y - ankle_y)
    leg = moved_by(*(f"J_Bip_{s}_{n}" for s in "LR" for n in ("UpperLeg", "LowerLeg", "Foot", "ToeBase")))
    lower = (torso & (y <= waist)) | (leg & (along_leg < outfit.bottom))
    rgb[lower] = palette.top if outfit.top_is_bottom else palette.bottom
    rgb[leg & (along_leg >= max(outfit.legwear, outfit.bottom)) & (along_leg < outfit.shoes)] = palette.legwear
    rgb[leg & ((along_leg >= outfit.shoes) | moved_by("J_Bip_L_ToeBase", "J_Bip_R_ToeBase"))] = palette.shoes

    head = moved_by("J_Bip_C_Head")
    eyes = body.eye_faces
    rgb[eyes] = (0.97, 0.97, 0.97)
    for sign in (1.0, -1.0):
        one = eyes & (np.sign(x) == sign)
        if not one.any():
            continue
        c = centroid[one]
        center, r = c.mean(axis=0), np.ptp(c[:, 2]) / 2
        front = one.copy()
        front[one] = c[:, 2] > center[2] + 0.35 * r
        rgb[front] = palette.eyes * 0.5
        # anime eyes: paint the lids around the eyeball, the iris below a dark lash line
        dx, dy = (x - center[0]) / (1.25 * r), (y - center[1]) / (1.5 * r)
        around = head & ~eyes & (z > center[2]) & (dx ** 2 + dy ** 2 < 1.0)
        rgb[around & (dy <= 0.35)] = palette.eyes
        rgb[around & (dy > 0.35)] = palette.eyes * 0.15
    return rgb

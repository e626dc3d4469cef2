"""Draw a skeleton over a rendered image (previews, dataset inspection, docs)."""

from __future__ import annotations

import numpy as np

from drive_core.render.camera import Camera
from drive_core.skeleton import Skeleton

#: RGB per joint group.
GROUP_COLORS = {"body": (40, 120, 255), "hair": (230, 30, 160), "cloth": (20, 170, 60), "accessory": (255, 140, 0)}


def draw_skeleton(image: np.ndarray, camera: Camera, skeleton: Skeleton, joint_radius: float = 2.5) -> np.ndarray:
    """image: (H, W, 3) uint8 rendered with `camera` -> a copy with bones as lines and joints as
    dots, coloured by group."""
    from PIL import Image, ImageDraw

    canvas = Image.fromarray(np.ascontiguousarray(image[..., :3]))
    draw = ImageDraw.Draw(canvas)
    pixels, depth = camera.project(skeleton.positions)
    visible = depth > camera.near
    for parent, child in skeleton.bones():
        if visible[parent] and visible[child]:
            color = GROUP_COLORS[skeleton.groups[child]]
            draw.line([tuple(pixels[parent]), tuple(pixels[child])], fill=color, width=1)
    for j in np.flatnonzero(visible):
        x, y = pixels[j]
        r = joint_radius
        draw.ellipse([x - r, y - r, x + r, y + r], fill=GROUP_COLORS[skeleton.groups[j]], outline=(0, 0, 0))
    return np.asarray(canvas)

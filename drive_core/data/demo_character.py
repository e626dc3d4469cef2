"""The bundled demo character: a stylised T-pose figure with long hair and a skirt, built from
primitives, converted to Gaussians through the mesh path. Written to assets/demo/ by

    python -m drive_core.data.demo_character assets/demo/demo_character.ply

It faces +Z with +Y up, feet at y=0 and is 1.6 m tall (metres). The same seed gives the same bytes.
"""

from __future__ import annotations

import argparse

import numpy as np
from drive_core.io import save_gaussians
from drive_core.io.mesh import mesh_to_gaussians

SKIN = (0.96, 0.80, 0.69)
HAIR = (0.33, 0.20, 0.45)
TOP = (0.90, 0.92, 0.97)
SKIRT = (0.18, 0.28, 0.55)
LEGS = (0.15, 0.15, 0.18)
SHOES = (0.45, 0.12, 0.12)
EYES = (0.10, 0.10, 0.20)


#: The part colours by part name (the rig checks find each splat's part by its colour).
PART_COLORS = {"skin": SKIN, "hair": HAIR, "top": TOP, "skirt": SKIRT, "legs": LEGS, "shoes": SHOES, "eyes": EYES}


def splat_parts(colors: np.ndarray) -> np.ndarray:
    """Base colours (N, 3) in [0, 1] of the demo's splats -> (N,) part names (PART_COLORS keys):
    the part whose colour is nearest."""
    names = list(PART_COLORS)
    palette = np.array([PART_COLORS[n] for n in names])
    return np.array(names)[np.argmin(((colors[:, None, :] - palette[None]) ** 2).sum(-1), axis=1)]


def _part(mesh, rgb, translate=(0.0, 0.0, 0.0), rotate=None, scale=None):
    """Colour a trimesh primitive and place it (optional per-axis scale, then rotation, then offset)."""
    import trimesh

    mesh = mesh.copy()
    if scale is not None:
        mesh.apply_scale(scale)
    if rotate is not None:
        axis, angle = rotate
        mesh.apply_transform(trimesh.transformations.rotation_matrix(angle, axis))
    mesh.apply_translation(translate)
    mesh.visual.face_colors = np.array([*(np.asarray(rgb) * 255), 255], dtype=np.uint8)
    return mesh


def _hair_cap(radius: float):
    """A sphere with the face cut away: the back and top of the head, plus a fringe."""
    from trimesh.creation import icosphere

    sphere = icosphere(3, radius)
    centroids = sphere.triangles_center
    keep = (centroids[:, 2] < 0.25 * radius) | (centroids[:, 1] > 0.45 * radius)
    sphere.update_faces(keep)
    sphere.remove_unreferenced_vertices()
    return sphere


def _skirt(top_radius: float, bottom_radius: float, length: float):
    """An open flared tube along -Y from y=0 (a surface of revolution)."""
    from trimesh.creation import revolve

    profile = np.array([[top_radius, 0.0], [0.5 * (top_radius + bottom_radius) + 0.01, -0.5 * length],
                        [bottom_radius, -length]])
    skirt = revolve(profile, sections=48)  # about +Z, z = profile's second column
    return skirt, ((1, 0, 0), -np.pi / 2)  # rotation taking +Z to +Y


def build_demo_mesh():
    """The demo figure as one coloured trimesh.Trimesh (T-pose, arms along ±X)."""
    import trimesh
    from trimesh.creation import box, capsule, cylinder, icosphere

    z_to_y = ((1, 0, 0), -np.pi / 2)  # trimesh builds capsules and cylinders along +Z
    z_to_x = ((0, 1, 0), np.pi / 2)
    skirt, skirt_rotation = _skirt(0.17, 0.3, 0.34)
    parts = [
        _part(icosphere(3, 0.13), SKIN, (0, 1.42, 0), scale=(1.0, 1.08, 1.0)),        # head
        _part(_hair_cap(0.142), HAIR, (0, 1.435, -0.01)),                              # hair cap
        _part(box((0.27, 0.46, 0.05)), HAIR, (0, 1.22, -0.115)),                        # long back hair
        _part(icosphere(2, 0.018), EYES, (-0.045, 1.43, 0.122)),
        _part(icosphere(2, 0.018), EYES, (0.045, 1.43, 0.122)),
        _part(cylinder(0.04, 0.12), SKIN, (0, 1.28, 0), rotate=z_to_y),                # neck
        _part(capsule(0.22, 0.14), TOP, (0, 1.07, 0), rotate=z_to_y, scale=(1.0, 1.0, 0.7)),  # torso
        _part(skirt, SKIRT, (0, 0.95, 0), rotate=skirt_rotation),                      # skirt
        _part(capsule(0.5, 0.045), TOP, (-0.44, 1.2, 0), rotate=z_to_x),               # right arm
        _part(capsule(0.5, 0.045), TOP, (0.44, 1.2, 0), rotate=z_to_x),                # left arm
        _part(icosphere(2, 0.05), SKIN, (-0.74, 1.2, 0)),                              # hands
        _part(icosphere(2, 0.05), SKIN, (0.74, 1.2, 0)),
        _part(capsule(0.72, 0.06), LEGS, (-0.09, 0.5, 0), rotate=z_to_y),              # legs
        _part(capsule(0.72, 0.06), LEGS, (0.09, 0.5, 0), rotate=z_to_y),
        _part(box((0.1, 0.07, 0.2)), SHOES, (-0.09, 0.035, 0.03)),                     # shoes
        _part(box((0.1, 0.07, 0.2)), SHOES, (0.09, 0.035, 0.03)),
    ]
    return trimesh.util.concatenate(parts)


def build_demo_gaussians(n_splats: int = 40_000, seed: int = 0):
    return mesh_to_gaussians(build_demo_mesh(), n_splats=n_splats, seed=seed).gaussians


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="write the bundled demo character")
    parser.add_argument("output")
    parser.add_argument("--splats", type=int, default=40_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    g = build_demo_gaussians(args.splats, args.seed)
    save_gaussians(args.output, g)
    print(f"wrote {args.output}: {len(g):,} splats")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

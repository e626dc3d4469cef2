"""What the hair, clothing and accessory generators need to know about a T-posed body."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d

from drive_core.data.body import Body
from drive_core.data.envelope import DepthField, RadialField, SphericalField
from drive_core.skeleton import BODY_JOINTS, CORE_BODY_JOINTS

_ARM_JOINTS = tuple(CORE_BODY_JOINTS.index(f"J_Bip_{s}_{n}") for s in "LR" for n in ("UpperArm", "LowerArm", "Hand"))
_HEAD = CORE_BODY_JOINTS.index("J_Bip_C_Head")


@dataclass(frozen=True)
class Anatomy:
    """joints: name -> (3,) float64 body joint positions. trunk: depth field of everything but
    the arms. hips: radial field about the hips' vertical axis of everything but the arms.
    head: spherical field of the head (ears included) about `head_center` (3,).
    eye_y, chin_y: heights of the eyes and the bottom of the chin. arm_clear_x: the smallest |x|
    of the arms (hair hanging beside the body stays inside it). height: head top over the feet.
    arm_profile: side ("L"/"R") -> (x (K,), radius (K,)) distance of the arm's surface from the
    straight T-pose arm axis, per 1 cm of x."""

    joints: dict[str, np.ndarray]
    trunk: DepthField
    hips: RadialField
    head: SphericalField
    head_center: np.ndarray
    eye_y: float
    chin_y: float
    arm_clear_x: float
    height: float
    arm_profile: dict[str, tuple[np.ndarray, np.ndarray]]

    def arm_radius(self, side: str, x: np.ndarray) -> np.ndarray:
        """(K,) radius of arm `side` at positions x (K,) along it."""
        xs, radius = self.arm_profile[side]
        return np.interp(x, xs, radius)

    def j(self, name: str) -> np.ndarray:
        """(3,) position of body joint J_Bip_`name` (e.g. "C_Head", "L_Hand")."""
        return self.joints[f"J_Bip_{name}"]

    @staticmethod
    def of(body: Body) -> "Anatomy":
        verts = body.vertices.astype(np.float64)
        skin = ~body.eye_faces
        skin_vertices = np.unique(body.faces[skin])
        dominant = np.full(len(verts), -1)
        dominant[skin_vertices] = body.weights[skin_vertices].argmax(axis=1)
        trunk_points = verts[(dominant >= 0) & ~np.isin(dominant, _ARM_JOINTS)]
        arm_points = verts[np.isin(dominant, _ARM_JOINTS)]
        head_points = verts[body.weights[:, _HEAD] > 0.5]
        eyes = verts[np.unique(body.faces[body.eye_faces])]
        eye_y = float(eyes[:, 1].mean())
        skull = head_points[head_points[:, 1] > eye_y]
        center = np.array([0.0, eye_y, 0.5 * (skull[:, 2].min() + skull[:, 2].max())])
        joints = {n: body.joints[i].astype(np.float64) for i, n in enumerate(BODY_JOINTS)}
        hips = joints["J_Bip_C_Hips"]
        profile = {}
        for side, sign in (("L", 1.0), ("R", -1.0)):
            axis = joints[f"J_Bip_{side}_UpperArm"]
            arm = arm_points[arm_points[:, 0] * sign > 0]
            cell = np.round((arm[:, 0] - axis[0]) / 0.01).astype(np.int64)
            dist = np.hypot(arm[:, 1] - axis[1], arm[:, 2] - axis[2])
            radius = np.zeros(cell.max() - cell.min() + 1)
            np.maximum.at(radius, cell - cell.min(), dist)
            xs = axis[0] + 0.01 * np.arange(cell.min(), cell.max() + 1)
            order = np.argsort(xs)
            profile[side] = (xs[order], maximum_filter1d(radius, 3)[order])
        return Anatomy(
            joints=joints,
            trunk=DepthField.build(trunk_points),
            hips=RadialField.build(trunk_points[trunk_points[:, 1] < hips[1] + 0.25], float(hips[0]), float(hips[2])),
            head=SphericalField.build(head_points, center),
            head_center=center,
            eye_y=eye_y,
            chin_y=float(head_points[np.abs(head_points[:, 0]) < 0.02, 1].min()),
            arm_clear_x=float(np.abs(arm_points[:, 0]).min()),
            height=float(verts[:, 1].max()),
            arm_profile=profile,
        )

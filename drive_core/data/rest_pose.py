"""Rest poses other than the T-pose for synthetic characters.

Real rigged characters are bound in T-poses, A-poses and anything between, with the feet
together or apart and the elbows a little bent; a rigger trained only on T-posed bodies learns
where arms and feet usually are instead of reading them off the geometry. A character is built
in the T-pose (every generator assumes it), then posed as a whole: the body's arm and leg joints
turn (forward kinematics over the full skeleton, so sleeves and other chains follow their
parents), the mesh follows by linear blend skinning on its own dense weights, and the result is
the character's new bind pose, feet back on the ground.

Angles are degrees; the character faces +Z with its left side at +X (VRoid convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drive_core.pose import blend_dense, skeleton_motion, skinning_matrices
from drive_core.rotation import axis_angle_matrix, matrix_to_quat
from drive_core.skeleton import Skeleton


@dataclass(frozen=True)
class RestPose:
    """arm_drop: how far both upper arms come down from horizontal (0 the T-pose, 45 an
    A-pose, 80 hanging at the sides). elbow_bend: forearms bent forwards. leg_spread: each leg
    turned outwards from the T-pose's stance (negative: inwards, feet closer). knee_bend: the
    shins bent backwards at the knees."""

    arm_drop: float = 0.0
    elbow_bend: float = 0.0
    leg_spread: float = 0.0
    knee_bend: float = 0.0

    def local_rotations(self, skeleton: Skeleton) -> np.ndarray:
        """(J, 3, 3) rotations of each joint relative to the T-pose (identity for most)."""
        rot = np.tile(np.eye(3), (len(skeleton), 1, 1))
        x, y, z = np.eye(3)
        for side, sign in (("L", 1.0), ("R", -1.0)):
            turns = ((f"J_Bip_{side}_UpperArm", z, -sign * self.arm_drop),   # +X arm swings to -Y
                     (f"J_Bip_{side}_LowerArm", y, -sign * self.elbow_bend),  # forearm swings to +Z
                     (f"J_Bip_{side}_UpperLeg", z, sign * self.leg_spread),   # left foot moves to +X
                     (f"J_Bip_{side}_LowerLeg", x, self.knee_bend))           # foot swings to -Z
            for name, axis, degrees in turns:
                if name in skeleton.names and degrees:
                    rot[skeleton.names.index(name)] = axis_angle_matrix(axis, np.radians(degrees))
        return rot


def pose_character(vertices: np.ndarray, weights: np.ndarray, skeleton: Skeleton,
                   pose: RestPose) -> tuple[np.ndarray, Skeleton]:
    """Vertices (V, 3) with dense skin weights (V, J) over `skeleton` (J joints, rest = the
    T-pose) -> (posed vertices (V, 3) float32, the skeleton at its posed joint positions), both
    shifted so the lowest vertex is at y = 0."""
    rotations = matrix_to_quat(pose.local_rotations(skeleton)).astype(np.float32)[None]
    motion = skeleton_motion(skeleton, rotations)
    posed = blend_dense(vertices, weights, skinning_matrices(motion, skeleton)[0])
    joints = motion.global_positions()[0].astype(np.float64)
    lift = np.array([0.0, posed[:, 1].min(), 0.0])
    moved = Skeleton(skeleton.names, skeleton.parents, (joints - lift).astype(np.float32), skeleton.groups)
    return (posed - lift).astype(np.float32), moved

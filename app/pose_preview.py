"""A pose preview: local rotations added at some joints on top of the shown pose (the rotate gizmo
in pose mode). It never edits the rest skeleton; "Reset to rest" clears it. Pure numpy.

The shown pose comes as skinning matrices M_j = G_j · T(−rest_j) (drive_core.pose: the
bind transform of a joint is the translation to its rest head), so the joint's global transform
is G_j = M_j · T(rest_j). A local rotation L_k at joint k is inserted forward-kinematics style:
every joint keeps its transform relative to its parent,

    G'_j = G'_parent · G_parent⁻¹ · G_j · L_j          (L_j = I where nothing was added)

so joint k turns about its own head and its descendants follow. Everything is in the frame of
the matrices (the studio's, as shown).
"""

from __future__ import annotations

import numpy as np


def _translation(v: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = v
    return t


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation nearest `m` (drops the scale and shear a gizmo's float32 maths adds)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=np.float64))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


class PosePreview:
    """rotations: {joint: (3, 3) local rotation}. revision: increases with every change (the
    viewport re-uploads the pose when it does)."""

    def __init__(self):
        self.rotations: dict[int, np.ndarray] = {}
        self.revision = 0

    @property
    def empty(self) -> bool:
        return not self.rotations

    def clear(self) -> None:
        if self.rotations:
            self.rotations = {}
            self.revision += 1

    def set_local(self, joint: int, rotation: np.ndarray) -> None:
        self.rotations[int(joint)] = nearest_rotation(rotation)
        self.revision += 1

    def globals(self, matrices: np.ndarray, rest: np.ndarray, parents: np.ndarray, skip: int | None = None
                ) -> np.ndarray:
        """(J, 4, 4) float64 global joint transforms of the pose with the preview added (the
        rotation at `skip`, if given, left out: what the joint's own rotation applies to)."""
        m = np.asarray(matrices, dtype=np.float64)
        rest = np.asarray(rest, dtype=np.float64)
        g = m.copy()
        g[:, :3, 3] = np.einsum("jab,jb->ja", m[:, :3, :3], rest) + m[:, :3, 3]  # G_j = M_j · T(rest_j)
        if not self.rotations:
            return g
        out = g.copy()
        for j, p in enumerate(np.asarray(parents)):
            if p >= 0:
                out[j] = out[p] @ np.linalg.inv(g[p]) @ g[j]
            local = self.rotations.get(j)
            if local is not None and j != skip:
                turn = np.eye(4)
                turn[:3, :3] = local
                out[j] = out[j] @ turn
        return out

    def apply(self, matrices: np.ndarray | None, rest: np.ndarray, parents: np.ndarray) -> np.ndarray | None:
        """Skinning matrices (J, 4, 4) float32 of the shown pose with the preview added
        (`matrices` unchanged when the preview is empty or there is no pose)."""
        if matrices is None or not self.rotations:
            return matrices
        g = self.globals(matrices, rest, parents)
        rest = np.asarray(rest, dtype=np.float64)
        return np.stack([g[j] @ _translation(-rest[j]) for j in range(len(g))]).astype(np.float32)

    def set_global(self, joint: int, target: np.ndarray, matrices: np.ndarray, rest: np.ndarray,
                   parents: np.ndarray) -> None:
        """Set joint's local rotation so that its global rotation becomes target[:3, :3] (the
        gizmo's matrix after a drag; its translation is ignored: a joint turns about its head)."""
        base = self.globals(matrices, rest, parents, skip=joint)[joint]
        self.set_local(joint, base[:3, :3].T @ nearest_rotation(np.asarray(target, dtype=np.float64)[:3, :3]))

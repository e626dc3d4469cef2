"""The joint gizmo over the viewport (ImGuizmo from imgui_bundle): arrows and planes to move the
selected joint at rest, rings to turn it in pose mode (a pose preview, app/pose_preview.py).

ImGuizmo takes OpenGL-style matrices as 16 floats column by column; the camera here is
drive_core.render.camera's (`view`, `projection()`), in the studio's frame. The gizmo must be
processed before the viewport's own mouse button is submitted in the frame, or imgui reports an
item hovered and ImGuizmo refuses to start a drag; `JointGizmo.manipulate` therefore runs first
and draws into a draw-list channel above the image (see app/viewport_window.py).

`JointGizmo` tracks the drag's life: `started` on the frame a drag begins, `moved` while it
changes the matrix, `finished` on the frame it ends, so a drag maps to one undo step.
"""

from __future__ import annotations

import numpy as np
from imgui_bundle import imguizmo

_gizmo = imguizmo.im_guizmo

TRANSLATE = "translate"
ROTATE = "rotate"
_OPERATIONS = {TRANSLATE: _gizmo.OPERATION.translate, ROTATE: _gizmo.OPERATION.rotate}
GIZMO_SIZE = 0.12  # of the view's height (clip space)


def to_matrix16(m: np.ndarray) -> "_gizmo.Matrix16":
    """(4, 4) column-vector matrix -> ImGuizmo's 16 floats, column by column."""
    return _gizmo.Matrix16(np.asarray(m, dtype=np.float64).T.reshape(16).tolist())


def from_matrix16(m: "_gizmo.Matrix16") -> np.ndarray:
    return np.asarray(m.values, dtype=np.float64).reshape(4, 4).T.copy()


def begin_frame() -> None:
    """Once a frame, before any gizmo is drawn."""
    _gizmo.begin_frame()


class JointGizmo:
    """active: a drag is in progress. started / moved / finished: what the last `manipulate` did."""

    def __init__(self):
        self.active = False
        self.started = self.moved = self.finished = False

    @staticmethod
    def hovered() -> bool:
        """The mouse is over a handle, or a handle is being dragged (the view must not orbit)."""
        return bool(_gizmo.is_over() or _gizmo.is_using())

    def manipulate(self, camera, origin: tuple[float, float], size: tuple[float, float], matrix: np.ndarray,
                   operation: str) -> np.ndarray:
        """Draw the gizmo for the object at `matrix` (4, 4, studio frame) seen by `camera` in the
        screen rectangle (origin, size); returns the matrix after this frame's drag (unchanged
        when nothing is dragged). Call with the target draw list current (set_drawlist)."""
        _gizmo.set_drawlist()
        _gizmo.set_orthographic(False)
        _gizmo.set_rect(origin[0], origin[1], size[0], size[1])
        _gizmo.set_gizmo_size_clip_space(GIZMO_SIZE)
        obj = to_matrix16(matrix)
        _gizmo.push_id(operation)
        changed = _gizmo.manipulate(to_matrix16(camera.view), to_matrix16(camera.projection()),
                                    _OPERATIONS[operation], _gizmo.MODE.world, obj)
        using = bool(_gizmo.is_using())
        _gizmo.pop_id()
        self.started = using and not self.active
        self.finished = self.active and not using
        self.moved = bool(changed) and using
        self.active = using
        return from_matrix16(obj) if changed else np.asarray(matrix, dtype=np.float64)

    def reset(self) -> None:
        """Forget a drag (the selection went away mid-drag)."""
        self.active = self.started = self.moved = self.finished = False

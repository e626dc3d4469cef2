"""Which version of the document's splats the viewport holds: its own, or a display variant
(app/overlays.py: the selected joint's weights as a heat map, the splat centres as points).

A change of colours alone (another joint's heat map, the heat map on or off) uploads colours only
(`Viewport.recolor`); a change of shape (splat centres on or off) uploads the variant whole.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from app.overlays import display_variant
from drive_core.gaussians import Gaussians


class SplatVariant:
    """shown: (document revision, points, heat key) the viewport holds; heat key None: the
    splats' own colours (None before the first upload)."""

    def __init__(self):
        self.shown: tuple | None = None

    def uploaded(self, revision: int) -> None:
        """The viewport was just given the document's own splats."""
        self.shown = (revision, False, None)

    def update(self, viewport, gaussians: Gaussians, revision: int, points: bool, heat: tuple | None,
               heat_colors: Callable[[], np.ndarray]) -> None:
        """Show `gaussians` as points or not, and heat-mapped (`heat_colors()`, whenever the key
        `heat` is not None) or in their own colours."""
        wanted = (revision, points, heat)
        if wanted == self.shown:
            return
        colors = None if heat is None else heat_colors()
        if self.shown is not None and self.shown[:2] == wanted[:2]:
            viewport.recolor(display_variant(gaussians, colors).sh)
        else:
            viewport.show_variant(display_variant(gaussians, colors, points))
        self.shown = wanted

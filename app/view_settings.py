"""The display and editing toggles the panels switch and the viewport follows: the skeleton
overlay (and X-ray), the weights heat map, splat centres as points, mirrored edits. All but the
heat map are kept in the preferences (app/preferences.py)."""

from __future__ import annotations

from dataclasses import dataclass

from app.preferences import Preferences


@dataclass
class ViewSettings:
    show_skeleton: bool = True
    xray: bool = True
    show_points: bool = False
    show_weights: bool = False
    mirror_edits: bool = False

    @classmethod
    def from_prefs(cls, prefs: Preferences) -> "ViewSettings":
        return cls(show_skeleton=prefs.show_skeleton, xray=prefs.xray, show_points=prefs.show_points,
                   mirror_edits=prefs.mirror_edits)

    def store(self, prefs: Preferences) -> None:
        """Copy the remembered toggles into `prefs` (the caller saves them)."""
        prefs.show_skeleton, prefs.xray = self.show_skeleton, self.xray
        prefs.show_points, prefs.mirror_edits = self.show_points, self.mirror_edits

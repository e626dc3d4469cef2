"""app.overlays: heat-map colours from a top-4 skin and splat centres as points (no GL)."""

from __future__ import annotations

import numpy as np

from app.overlays import HEAT_COLORS, display_variant, heat_colors, joint_weights
from drive_core.sh import sh_to_rgb
from test_gui import orange_blob


def test_joint_weights_sum_the_slots_naming_the_joint():
    index = np.array([[0, 1, 2, 0], [3, 3, 0, 0]])
    weight = np.array([[0.5, 0.3, 0.2, 0.0], [0.6, 0.4, 0.0, 0.0]])
    np.testing.assert_allclose(joint_weights(index, weight, 3), [0.0, 1.0])
    np.testing.assert_allclose(joint_weights(index, weight, 0), [0.5, 0.0])


def test_heat_variant_shows_exact_colours_and_points_shrink():
    g = orange_blob(200)
    colors = heat_colors(np.linspace(0, 1, 200))
    np.testing.assert_allclose(colors[[0, -1]], HEAT_COLORS[[0, -1]], atol=1e-6)
    shown = display_variant(g, colors)
    dirs = np.tile([0.0, 0.0, 1.0], (200, 1))
    np.testing.assert_allclose(sh_to_rgb(shown.sh, dirs), colors, atol=1e-5)
    np.testing.assert_array_equal(shown.means, g.means)
    dots = display_variant(g, points=True)
    assert dots.scales.max() < 1e-3 and dots.opacities.min() > 0.98
    np.testing.assert_array_equal(dots.sh, g.sh)
    assert display_variant(g) is g


class RecordingViewport:
    """What SplatVariant asks of the viewport: whole uploads and colour-only ones."""

    def __init__(self):
        self.calls: list[tuple[str, object]] = []

    def show_variant(self, g):
        self.calls.append(("upload", g))

    def recolor(self, sh):
        self.calls.append(("colours", sh))


def test_variant_uploads_colours_only_when_the_shape_stays():
    from app.splat_variant import SplatVariant

    g, vp, variant = orange_blob(50), RecordingViewport(), SplatVariant()
    heat = heat_colors(np.linspace(0, 1, 50))
    variant.uploaded(revision=1)
    variant.update(vp, g, 1, False, None, lambda: heat)
    assert vp.calls == []  # the splats themselves are shown already
    variant.update(vp, g, 1, False, (0, 3), lambda: heat)  # the heat map on
    variant.update(vp, g, 1, False, (0, 4), lambda: heat[::-1])  # another joint
    variant.update(vp, g, 1, False, None, lambda: heat)  # the heat map off
    assert [kind for kind, _ in vp.calls] == ["colours"] * 3
    np.testing.assert_array_equal(vp.calls[0][1], display_variant(g, heat).sh)
    np.testing.assert_array_equal(vp.calls[2][1], g.sh)
    variant.update(vp, g, 1, True, (0, 4), lambda: heat)  # splat centres: the shape changes
    variant.update(vp, g, 1, True, (0, 5), lambda: heat)  # ... then only the colours again
    variant.update(vp, g, 1, False, (0, 5), lambda: heat)
    assert [kind for kind, _ in vp.calls[3:]] == ["upload", "colours", "upload"]
    assert vp.calls[3][1].scales.max() < 1e-3
    variant.update(vp, g, 1, False, (0, 5), lambda: heat)
    assert len(vp.calls) == 6  # nothing changed: nothing uploaded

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

"""The moving view's splat budget: the renderer gets what the rest of the UI frame leaves of
LOD_FRAME_MS, at the splats per millisecond of its last render."""

from __future__ import annotations

import pytest

from app.viewport import LOD_FRAME_MS, LOD_MIN_RENDER_MS, LOD_MIN_SPLATS, steered_budget


def test_the_budget_fills_what_the_rest_of_the_frame_leaves():
    # 40k splats took 20 ms (2k a millisecond); the panels and the composite took 42 ms
    rest = LOD_FRAME_MS - 30.0
    assert steered_budget(40_000, 20.0, rest, 100_000) == pytest.approx(60_000, abs=1)
    # a slower UI leaves less: the budget shrinks in proportion to the renderer's share
    assert steered_budget(40_000, 20.0, LOD_FRAME_MS - 10.0, 100_000) == pytest.approx(20_000, abs=1)


def test_the_budget_keeps_a_floor_and_never_exceeds_the_set():
    # a UI frame already over the target still leaves the renderer LOD_MIN_RENDER_MS
    assert steered_budget(40_000, 20.0, 2 * LOD_FRAME_MS, 10**6) == pytest.approx(2_000 * LOD_MIN_RENDER_MS, abs=1)
    assert steered_budget(6_000, 50.0, 2 * LOD_FRAME_MS, 10**6) == LOD_MIN_SPLATS
    assert steered_budget(40_000, 1.0, 0.0, 50_000) == 50_000
    # a render that measured 0 ms counts as 1 ms (no division by zero, no runaway budget)
    assert steered_budget(10_000, 0.0, 0.0, 10**9) == int(10_000 * LOD_FRAME_MS)

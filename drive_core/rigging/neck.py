"""Geometry after learning: a head joint placed above the character's neck is lowered onto it.

On big-headed characters (chibi figures, hats) the body model puts the head and neck joints too
high: on the unseen stylised files by 0.05-0.15 of the height H, where no realistic val file's
head or neck is off by 0.03 H. The neck itself shows in the splats: going down from the top of
the character along its centre line (the Gaussians within COLUMN of the median x), the width of
thin slices grows through the head, then narrows to the neck before the shoulders widen again.
`neck_height` finds that narrowest slice; `head_onto_neck` moves the head and neck joints down
together when the head joint lies more than MIN_DROP above it (never up, and never by more than
MAX_DROP: on the training rigs where the first narrowing was not the neck, it lay farther down).

On the real training rigs the reference head joint lies within 0.03 H of the narrowest slice on
12 of 16 stylised files (median 0.009 H above it) and 0.015-0.032 H above it on 34 of 61 realistic
ones; on the others the slice lies 0.18-0.30 H lower, beyond MAX_DROP.
"""

from __future__ import annotations

import numpy as np

from drive_core.skeleton import BODY_JOINTS

#: Half-width (fractions of H) of the centre column whose slices are measured, their spacing,
#: and how far below the top the neck is looked for.
COLUMN = 0.12
SLICE = 0.005
SEARCH = 0.6
#: Slices averaged (a running mean) before the widest and narrowest are found.
SMOOTHING = 5
#: The head's widest slice ends where the width falls below this share of it; the neck's
#: narrowest slice ends where the width grows past NECK_GROWTH times it (or by NECK_GROWTH_MIN H).
HEAD_DROP = 0.75
NECK_GROWTH = 1.25
NECK_GROWTH_MIN = 0.01
#: The head joint goes this far above the narrowest slice.
HEAD_ABOVE_NECK = 0.01
#: Moves (fractions of H) smaller than MIN_DROP are left to the model; a narrowing more than
#: MAX_DROP below the model's head joint is not taken for the neck.
MIN_DROP = 0.05
MAX_DROP = 0.16
_NECK, _HEAD = BODY_JOINTS.index("J_Bip_C_Neck"), BODY_JOINTS.index("J_Bip_C_Head")


def slice_widths(points: np.ndarray, height: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian means (N, 3), +Y up, facing +Z -> (heights (S,) from the top down in steps of
    SLICE·H, widths (S,)): the x extent of the means within COLUMN·H of their median x and within
    SLICE·H of each height (0 where fewer than 4 means), over SEARCH·H below the top."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0), np.zeros(0)
    column = points[np.abs(points[:, 0] - np.median(points[:, 0])) < COLUMN * height]
    count = int(SEARCH / SLICE)
    top, step = column[:, 1].max(), SLICE * height
    heights = top - step * np.arange(count)
    bins = np.floor((top - column[:, 1]) / step + 0.5).astype(np.int64)
    keep = (bins >= 0) & (bins < count)
    bins, x = bins[keep], column[keep, 0]
    low, high = np.full(count + 2, np.inf), np.full(count + 2, -np.inf)
    np.minimum.at(low, bins + 1, x)
    np.maximum.at(high, bins + 1, x)
    tally = np.bincount(bins + 1, minlength=count + 2)
    # each slice: its bin and the two beside it (SLICE·H on either side)
    lo = np.minimum(np.minimum(low[:-2], low[1:-1]), low[2:])
    hi = np.maximum(np.maximum(high[:-2], high[1:-1]), high[2:])
    n = tally[:-2] + tally[1:-1] + tally[2:]
    return heights, np.where(n >= 4, hi - lo, 0.0)


def neck_height(points: np.ndarray, height: float = 1.0) -> float | None:
    """The height of the narrowest slice below the head's widest one (module docstring) for
    Gaussian means (N, 3) in the canonical frame, or None when the width never narrows."""
    heights, widths = slice_widths(points, height)
    if len(widths) < SMOOTHING:
        return None
    window = np.ones(SMOOTHING)
    # a running mean over the slices there are (the ends average fewer, not zeros past the ends)
    smooth = np.convolve(widths, window, mode="same") / np.convolve(np.ones_like(widths), window, mode="same")
    below_head = np.flatnonzero(smooth < HEAD_DROP * np.maximum.accumulate(smooth))
    if len(below_head) == 0:
        return None
    rest = smooth[below_head[0]:]  # from the first slice narrower than the head, downwards
    narrowest = np.minimum.accumulate(rest)
    grown = np.flatnonzero(rest >= np.maximum(narrowest * NECK_GROWTH, narrowest + NECK_GROWTH_MIN * height))
    end = grown[0] if len(grown) else len(rest)
    return float(heights[below_head[0] + int(np.argmin(rest[:end]))])


def head_onto_neck(body: np.ndarray, points: np.ndarray, height: float = 1.0) -> np.ndarray:
    """body (25, 3) joints in BODY_JOINTS order, canonical Gaussian means (N, 3) -> (25, 3) with the
    head and neck joints lowered together so that the head lies HEAD_ABOVE_NECK·H above the
    narrowest slice of `neck_height`, when it lay between MIN_DROP and MAX_DROP (fractions of H)
    above that place; otherwise unchanged."""
    out = np.array(body)
    neck = neck_height(points, height)
    drop = None if neck is None else out[_HEAD, 1] - (neck + HEAD_ABOVE_NECK * height)
    if drop is not None and MIN_DROP * height < drop < MAX_DROP * height:
        out[[_NECK, _HEAD], 1] -= drop
    return out

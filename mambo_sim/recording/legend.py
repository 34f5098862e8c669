"""Where a time-series view's legend goes so that it covers no curve.

rerun's plot legend is drawn inside the plot, in one of its four corners, over whatever
is there; with a comparison's six entries (x and x_r of three designs) it covers a third
of a Fig. 6 panel.  ``place_legend`` picks the corner the data leaves emptiest and, if
every corner has data under the legend's box, the vertical range that makes room for it
above (or below) the curves.  The box is estimated from the number of entries: the
default layout's panels are ~250 px high and a legend row ~18 px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROW_FRACTION = 0.075  # of a panel's height, one legend row
WIDTH_FRACTION = 0.4  # of a panel's width, the legend's box
PAD_FRACTION = 0.04  # above and below the data when the range is set
MAX_HEIGHT_FRACTION = 0.6
#: Corners in the order preferred on a tie (as the viewer's default: top right first).
CORNERS = ("RightTop", "LeftTop", "RightBottom", "LeftBottom")


@dataclass(frozen=True)
class LegendPlace:
    corner: str  # rerun.blueprint.components.Corner2D member name
    y_range: tuple[float, float] | None  # None: the viewer's own fit (nothing to make room for)


def place_legend(
    series: list[tuple[np.ndarray, np.ndarray]], entries: int, t_end: float
) -> LegendPlace:
    """The corner and y range for a legend of ``entries`` rows over ``series`` ((t, v) pairs,
    t in s from 0 to ``t_end``)."""
    parts = [(np.asarray(t, float), np.asarray(v, float)) for t, v in series]
    parts = [(t[np.isfinite(v)], v[np.isfinite(v)]) for t, v in parts]
    parts = [(t, v) for t, v in parts if len(v)]
    if not parts or t_end <= 0:
        return LegendPlace(CORNERS[0], None)
    t = np.concatenate([p[0] for p in parts]) / t_end
    v = np.concatenate([p[1] for p in parts])
    lo, hi = float(v.min()), float(v.max())
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    if hi <= lo:
        lo, hi = lo - span / 2, hi + span / 2
    h = min(MAX_HEIGHT_FRACTION, ROW_FRACTION * entries + PAD_FRACTION)
    best: tuple[float, str] | None = None
    for corner in CORNERS:
        under = (t >= 1 - WIDTH_FRACTION) if corner.startswith("Right") else (t <= WIDTH_FRACTION)
        # how far the range must grow so the data under the box stays clear of it
        if corner.endswith("Top"):
            m = float(v[under].max()) if under.any() else lo
            grow = max(0.0, lo + (m - lo) / (1 - h) - hi)
        else:
            m = float(v[under].min()) if under.any() else hi
            grow = max(0.0, lo - (hi - (hi - m) / (1 - h)))
        if best is None or grow < best[0] - 1e-12 * span:
            best = (grow, corner)
    assert best is not None  # CORNERS is not empty
    grow, corner = best
    if grow <= 0:
        return LegendPlace(corner, None)
    pad = PAD_FRACTION * span
    if corner.endswith("Top"):
        return LegendPlace(corner, (lo - pad, hi + grow + pad))
    return LegendPlace(corner, (lo - grow - pad, hi + pad))

"""The minor ticks of log axes, drawn the way matplotlib draws them at a fraction of the cost.

Owns :func:`minor_ticks_in_view`, which every log-scale figure of :mod:`resetfx.reports.plots` calls
once its data are plotted: matplotlib builds each minor tick as a handful of Python artists, which
was two thirds of a log-log sweep figure's drawing time; here they are one collection of grid lines
and one line of tick marks, the same pixels.
"""
from __future__ import annotations

import math

__all__ = ["minor_ticks_in_view"]


def minor_ticks_in_view(*axes) -> None:
    """Log axes' minor grid lines and tick marks drawn cheaply: matplotlib builds every minor tick
    as a handful of artists in Python (two thirds of a log-log sweep figure's draw went on them).

    On an axis that spans a decade or more, the minor ticks (2..9 times each power of ten in view,
    as matplotlib's log locator places them, unlabelled as it leaves them) become one collection
    of grid lines (the callers' axes have a grid) and one of tick marks, styled as matplotlib's own.  A narrower axis keeps
    matplotlib's minor ticks (it labels them there), limited to those in view: its log locator
    gives every minor tick of the whole decades around the view, though only those in view are drawn.
    Call it after the data are plotted (it reads the final view limits).
    """
    import matplotlib as mpl
    from matplotlib.collections import LineCollection
    from matplotlib.lines import TICKDOWN, TICKLEFT, Line2D
    from matplotlib.ticker import Locator, NullLocator

    class InView(Locator):
        def __init__(self, inner):
            self.inner = inner

        def __call__(self):
            lo, hi = sorted(self.axis.get_view_interval())
            return [t for t in self.inner() if lo <= t <= hi]

        def tick_values(self, vmin, vmax):
            return self.inner.tick_values(vmin, vmax)

    rc = mpl.rcParams
    for ax in axes:
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            if axis.get_scale() != "log":
                continue
            lo, hi = sorted(ax.get_xlim() if name == "x" else ax.get_ylim())
            if not (lo > 0 and hi >= 10 * lo):
                axis.set_minor_locator(InView(axis.get_minor_locator()))
                continue
            axis.set_minor_locator(NullLocator())
            pos = [m * 10.0 ** k for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
                   for m in range(2, 10) if lo <= m * 10.0 ** k <= hi]
            # data coordinate along the axis, axes fraction (0..1) across it
            along = ax.get_xaxis_transform() if name == "x" else ax.get_yaxis_transform()
            segs = [[(p, 0.0), (p, 1.0)] if name == "x" else [(0.0, p), (1.0, p)] for p in pos]
            ax.add_collection(LineCollection(segs, transform=along, colors=rc["grid.color"], alpha=0.3,
                                             linewidths=rc["grid.linewidth"], linestyles=rc["grid.linestyle"],
                                             zorder=1.5), autolim=False)
            # the tick marks: an artist of the axes, not one of its lines (what a figure's data is read from)
            zeros = [0.0] * len(pos)
            ax.add_artist(Line2D(pos if name == "x" else zeros, zeros if name == "x" else pos, transform=along,
                                 ls="none", marker=TICKDOWN if name == "x" else TICKLEFT,
                                 ms=rc[f"{name}tick.minor.size"], mew=rc[f"{name}tick.minor.width"],
                                 color=rc[f"{name}tick.color"], clip_on=False, zorder=2.01))

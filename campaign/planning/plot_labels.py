"""Names beside the points of a plot (`cts envelope`, `cts analyze`'s xy.png) that never
overlap one another and are never cut by the edge of the panel.

Points at one place (a grid repeated at several Mach numbers, repeat passes) share one
label, `NAME +N`. Each label tries a few places around its point, the flagged ones
(refused, outside tolerance) first; a label that fits nowhere is left out, and the
caller says how many were drawn.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

FLAGGED = "#d62728"
_GAP_PX = 3.0  # kept free around each label, so that two never touch
# Offsets in points from the point, and the text's alignment there: right, then left,
# then above and below.
_SPOTS = (
    (5, 3, "left", "bottom"),
    (5, -3, "left", "top"),
    (-5, 3, "right", "bottom"),
    (-5, -3, "right", "top"),
    (0, 6, "center", "bottom"),
    (0, -6, "center", "top"),
)


def label_places(
    ax: Axes,
    x: np.ndarray,
    y: np.ndarray,
    names: Sequence[str],
    flagged: np.ndarray,
    fontsize: float = 6.5,
) -> tuple[int, int]:
    """Label each place of the points inside the panel's limits where a label fits;
    returns (places labelled, places in view). Call it once the panel's limits, aspect
    and the figure's layout are final: the labels are placed on the drawn figure."""
    places: dict[tuple[float, float], list[int]] = {}
    (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
    for i in range(len(x)):
        if np.isfinite(x[i]) and np.isfinite(y[i]) and x0 <= x[i] <= x1 and y0 <= y[i] <= y1:
            places.setdefault((round(float(x[i]), 1), round(float(y[i]), 1)), []).append(i)
    groups = sorted(places.values(), key=lambda g: not any(flagged[j] for j in g))
    fig = ax.figure  # get_figure(root=True) is matplotlib 3.10's; our floor is 3.7
    assert isinstance(fig, Figure)  # the panels are never in a subfigure
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    renderer = canvas.get_renderer()
    ax.apply_aspect()
    frame = ax.get_window_extent(renderer)
    taken: list[Bbox] = []
    drawn = 0
    for group in groups:
        i = next((j for j in group if flagged[j]), group[0])
        more = f" +{len(group) - 1}" if len(group) > 1 else ""
        for dx, dy, ha, va in _SPOTS:
            text = ax.annotate(
                f"{names[i]}{more}",
                (x[i], y[i]),
                xytext=(dx, dy),
                textcoords="offset points",
                ha=ha,
                va=va,
                fontsize=fontsize,
                color=FLAGGED if flagged[i] else "0.15",
                zorder=9,
            )
            box = text.get_window_extent(renderer)
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1
            inside = inside and frame.y0 <= box.y0 and box.y1 <= frame.y1
            if inside and not any(box.overlaps(other) for other in taken):
                taken.append(box.expanded(1.0, 1.0).padded(_GAP_PX))
                drawn += 1
                break
            text.remove()
    return drawn, len(groups)

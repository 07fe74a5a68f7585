"""The collision envelope as a picture: walls, parent, reachable region, planned poses, paths.

`plot_envelope` is what `cts envelope MATRIX.yaml --png OUT.png` calls: it
takes the rig and plain arrays (planned movers, per-move clearance, which
points are refused) and writes one PNG. It computes nothing the planner
decides; it draws it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import numpy as np
import numpy.typing as npt
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon, Rectangle

from campaign.planning.plot_labels import label_places
from cts_core.clearance import store_vertices
from cts_core.kinematics import forward, nodes
from cts_core.rig import Rig
from cts_core.scene import Scene, scene_for, upper_wall_outlines

if TYPE_CHECKING:
    from cts_core.kinematics import Number

# More store outlines than this turn into a grey smear: draw every refused
# point's outline and this many of the rest, evenly spread.
MAX_OUTLINES = 40
_CMAP = "viridis"


class _PatchStyle(TypedDict):
    facecolor: str
    edgecolor: str
    hatch: str
    linewidth: float


@dataclass(frozen=True, eq=False)
class PlannedPoints:
    """What the plot needs of a plan, as plain arrays.

    movers_mm: (N, 3) dx, dyf, dym of each point, in run order.
    min_clearance_mm: (N,) clearance along the move into each point (from
        home for the first), as `cts plan` reports it.
    refused: (N,) True where the point is refused (unsafe pose or path).
    home_mm: (3,) movers of the rig's current position, or None.
    labels: optional names of the points, drawn next to refused ones.
    """

    movers_mm: np.ndarray
    theta_deg: float
    min_clearance_mm: np.ndarray
    refused: np.ndarray
    home_mm: np.ndarray | None = None
    labels: Sequence[str] | None = None
    # Where each move starts: index of the point moved from, -1 for home.
    # None: the previous point.
    from_index: np.ndarray | None = None
    # The route's legs when known, (L, 2, 3) start and end movers, with their clearance
    # (L,): drawn instead of one straight move per point (approach legs, park legs).
    legs_mm: np.ndarray | None = None
    legs_clearance_mm: np.ndarray | None = None


def reachable_mask(
    rig: Rig, theta_deg: float, x_mm: np.ndarray, y_mm: np.ndarray, n_beta: int = 121
) -> np.ndarray:
    """True on the (len(y), len(x)) grid where some alpha puts P_M there within the workspace.

    For a fixed beta the reachable P_M form a rectangle (x is dx plus a
    function of beta, y the mean of dyf and dym plus one); the union over the
    beta the rail allows, sampled finely, is the region.
    """
    ws = rig.workspace
    g = rig.geometry
    mask = np.zeros((len(y_mm), len(x_mm)), dtype=bool)
    b_max = np.radians(ws.max_beta_deg)
    for beta in np.linspace(-b_max, b_max, n_beta):
        d = g.support_length_mm * np.sin(beta)  # dym - dyf
        lo = max(ws.dyf_mm.min, ws.dym_mm.min - d)
        hi = min(ws.dyf_mm.max, ws.dym_mm.max - d)
        if lo > hi:
            continue
        corners = forward(
            np.array([ws.dx_mm.min, ws.dx_mm.max]),
            np.array([lo, hi]),
            np.array([lo + d, hi + d]),
            theta_deg,
            g,
        )
        x0, x1 = np.sort(np.asarray(corners.x_mm))
        y0, y1 = np.sort(np.asarray(corners.y_mm))
        mask |= ((x_mm >= x0) & (x_mm <= x1))[None, :] & ((y_mm >= y0) & (y_mm <= y1))[:, None]
    return mask


def draw_fixed_parts(ax: Axes, scene: Scene) -> None:
    """The test-section walls, access hole and parent bodies on a matplotlib axes."""
    s = scene.model.section
    grey = _PatchStyle(facecolor="0.75", edgecolor="0.3", hatch="///", linewidth=0.8)
    x0, x1 = s.upstream_x_mm - 150, s.downstream_x_mm + 350
    ax.add_patch(Rectangle((x0, s.floor_y_mm - 25), x1 - x0, 25, **grey))
    for outline in upper_wall_outlines(scene.model):
        v = outline.vertices_mm.copy()
        v[:, 0] = np.clip(v[:, 0], x0, x1)
        ax.add_patch(Polygon(v, closed=True, **grey))
    hole = scene.model.access_hole
    ax.annotate(
        "access hole",
        ((hole.x_min_mm + hole.x_max_mm) / 2, s.ceiling_y_mm + s.upper_wall_thickness_mm),
        xytext=(0, 6),
        textcoords="offset points",
        ha="center",
        fontsize=8,
    )
    for x in (s.upstream_x_mm, s.downstream_x_mm):
        ax.axvline(x, color="0.5", linestyle=":", linewidth=0.8)
    for body in scene.fixed[2:]:
        ax.add_patch(
            Polygon(
                body.vertices_mm,
                closed=True,
                facecolor="#c9b79c",
                edgecolor="#6b5a3e",
                linewidth=1.0,
                zorder=3,
            )
        )


def _draw_reachable(
    ax: Axes, rig: Rig, theta_deg: float, xlim: tuple[float, float], ylim: tuple[float, float]
) -> None:
    xs = np.linspace(*xlim, 500)
    ys = np.linspace(*ylim, 400)
    mask = reachable_mask(rig, theta_deg, xs, ys)
    ax.contourf(
        xs, ys, mask.astype(float), levels=[0.5, 1.5], colors=["#9ecae1"], alpha=0.35, zorder=1
    )
    ax.contour(
        xs,
        ys,
        mask.astype(float),
        levels=[0.5],
        colors=["#3182bd"],
        linewidths=1.0,
        linestyles="--",
        zorder=1,
    )


def _draw_poses(ax: Axes, scene: Scene, q: np.ndarray, theta: float, refused: np.ndarray) -> None:
    n = len(q)
    keep = np.zeros(n, dtype=bool)
    keep[np.linspace(0, n - 1, min(n, MAX_OUTLINES)).astype(int)] = True
    keep |= refused
    idx = np.flatnonzero(keep)
    nd = nodes(q[idx, 0], q[idx, 1], q[idx, 2], theta, scene.geometry)
    pm = np.column_stack((nd.pm_x_mm, nd.pm_y_mm))
    p1 = np.column_stack((nd.p1_x_mm, nd.p1_y_mm))
    p2 = np.column_stack((nd.p2_x_mm, nd.p2_y_mm))
    store = store_vertices(scene, pm, np.asarray(nd.alpha_deg))
    for k, i in enumerate(idx):
        bad = refused[i]
        colour, width, z = ("#d62728", 1.4, 6) if bad else ("0.25", 0.6, 4)
        ax.add_patch(
            Polygon(store[k], closed=True, fill=False, edgecolor=colour, linewidth=width, zorder=z)
        )
        chain = np.array([p1[k], p2[k], pm[k]])
        ax.plot(chain[:, 0], chain[:, 1], color=colour, linewidth=width * 0.8, alpha=0.5, zorder=z)


def _pose_paths(scene: Scene, starts: np.ndarray, ends: np.ndarray, theta_deg: float) -> np.ndarray:
    """P_M along each straight mover move, (M, 8, 2, 2) segments (the path is slightly curved)."""
    u = np.linspace(0.0, 1.0, 9)
    path = starts[:, None] + u[None, :, None] * (ends - starts)[:, None]
    flat = path.reshape(-1, 3)
    p = forward(flat[:, 0], flat[:, 1], flat[:, 2], theta_deg, scene.geometry)
    xy = np.column_stack((p.x_mm, p.y_mm)).reshape(len(starts), len(u), 2)
    return np.concatenate((xy[:, :-1, None], xy[:, 1:, None]), axis=2)


def _draw_paths(
    ax: Axes, scene: Scene, plan: PlannedPoints, refused: npt.NDArray[np.bool_], norm: Normalize
) -> tuple[LineCollection, npt.NDArray[np.float64], tuple[Number, Number] | None]:
    q = np.asarray(plan.movers_mm, dtype=np.float64).reshape(-1, 3)
    home = q[0] if plan.home_mm is None else np.asarray(plan.home_mm, dtype=np.float64)
    src = np.arange(len(q)) - 1 if plan.from_index is None else np.asarray(plan.from_index)
    starts = np.where((src < 0)[:, None], home, q[np.maximum(src, 0)])
    segs = _pose_paths(scene, starts, q, plan.theta_deg)  # (N, 8, 2, 2)
    if plan.legs_mm is not None and plan.legs_clearance_mm is not None:
        legs = np.asarray(plan.legs_mm, dtype=np.float64).reshape(-1, 2, 3)
        moved = _pose_paths(scene, legs[:, 0], legs[:, 1], plan.theta_deg)
        clear = np.asarray(plan.legs_clearance_mm, dtype=np.float64)
    else:
        moved = segs[~refused]
        clear = np.asarray(plan.min_clearance_mm, dtype=np.float64)[~refused]
    # matplotlib's stubs want a Sequence of lines, which an ndarray is not to a type checker;
    # an (M, 2, 2) array of segments works the same at runtime.
    lines = LineCollection(
        moved.reshape(-1, 2, 2),  # type: ignore[arg-type]  # see above
        cmap=_CMAP,
        norm=norm,
        linewidths=1.8,
        zorder=5,
    )
    lines.set_array(np.repeat(clear, moved.shape[1]))
    ax.add_collection(lines)
    # Refused moves are never made: drawn dotted red, for the eye only.
    ax.add_collection(
        LineCollection(
            segs[refused].reshape(-1, 2, 2),  # type: ignore[arg-type]  # an array, as above
            colors="#d62728",
            linewidths=1.0,
            linestyles=":",
            zorder=5,
        )
    )
    ends = segs[:, -1, 1]
    home_xy = (
        None
        if plan.home_mm is None
        else forward(home[0], home[1], home[2], plan.theta_deg, scene.geometry)
    )
    return lines, ends, None if home_xy is None else (home_xy.x_mm, home_xy.y_mm)


def clearance_top_mm(clearance_mm: np.ndarray) -> float:
    """The top of the clearance colour bar: the 95th percentile of the clearances (at
    least 20 mm), so that the close ones, which matter, get most of the colours."""
    finite = clearance_mm[np.isfinite(clearance_mm)]
    return max(20.0, float(np.percentile(finite, 95))) if finite.size else 20.0


def plot_envelope(
    rig: Rig,
    plan: PlannedPoints,
    out_png: str | Path,
    title: str = "",
    clearance_top: float | None = None,
) -> Path:
    """Draw the envelope and the plan to a PNG; returns its path.

    Two panels: the whole test section, and the same drawing at the extent of the
    points, labelled run and point where the labels fit (a campaign's points sit
    in a few tens of millimetres of a section a metre long). `clearance_top` is the
    top of the colour bar (`clearance_top_mm`): one for every picture of a plan, so that
    a colour means the same clearance in each; default this plan's own.
    """
    scene = scene_for(rig)
    s = scene.model.section
    q = np.asarray(plan.movers_mm, dtype=np.float64).reshape(-1, 3)
    refused = np.asarray(plan.refused, dtype=bool).reshape(-1)
    fig = Figure(figsize=(17, 6.8), dpi=110)  # savefig renders with Agg: no pyplot
    full, zoom = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.7, 1.0]})
    xlim = (s.upstream_x_mm - 60, s.downstream_x_mm + 260)
    ylim = (s.floor_y_mm - 40, s.ceiling_y_mm + s.upper_wall_thickness_mm + 110)
    if clearance_top is None:
        clearance_top = clearance_top_mm(np.asarray(plan.min_clearance_mm)[~refused])
    norm = Normalize(vmin=0.0, vmax=clearance_top)
    lines = _draw_panel(full, rig, scene, plan, q, refused, norm, xlim, ylim)
    n_bad = int(refused.sum())
    shown = min(len(q), MAX_OUTLINES) if len(q) else 0
    full.set_title(
        title
        or f"{rig.name}: collision envelope, {len(q)} points, {n_bad} refused "
        f"(outlines: {shown} of {len(q)} + every refused point)",
        fontsize=10,
    )
    if len(q):
        zx, zy = zoom_extent(scene, plan, q)
        _draw_panel(zoom, rig, scene, plan, q, refused, norm, zx, zy)
        box = Rectangle(
            (zx[0], zy[0]),
            zx[1] - zx[0],
            zy[1] - zy[0],
            fill=False,
            edgecolor="black",
            linestyle="--",
            linewidth=1.0,
            zorder=10,
        )
        full.add_patch(box)
    else:
        zoom.set_visible(False)
    if lines is not None:
        bar = fig.colorbar(lines, ax=zoom, fraction=0.06, pad=0.03, extend="max")
        bar.set_label(
            "clearance along each leg [mm]: dark is close, bright is far "
            f"(red line: margin {scene.margin_mm:g})"
        )
        bar.ax.axhline(scene.margin_mm, color="#d62728", linewidth=2)
    if len(q):  # once the layout is final: the labels are placed on the drawn figure
        labelled = _label_points(zoom, scene, plan, q, refused)
        zoom.set_title(
            f"the points, zoomed (dashed box at left): {zx[1] - zx[0]:.0f} mm wide\n{labelled}",
            fontsize=10,
        )
    full.legend(
        handles=_legend(plan.theta_deg, n_bad),
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16),
        ncol=3,
        fontsize=8,
        frameon=False,
    )
    out = Path(out_png)
    fig.savefig(out, bbox_inches="tight")
    return out


def zoom_extent(
    scene: Scene, plan: PlannedPoints, q: np.ndarray
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The zoomed panel's limits: every planned P_M, with a margin, at least 40 mm wide."""
    p = forward(q[:, 0], q[:, 1], q[:, 2], plan.theta_deg, scene.geometry)
    x, y = np.asarray(p.x_mm, dtype=float), np.asarray(p.y_mm, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if not x.size:
        return (-20.0, 20.0), (-20.0, 20.0)
    cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
    half_x = max(20.0, 0.6 * (x.max() - x.min()))
    half_y = max(15.0, 0.6 * (y.max() - y.min()))
    return (cx - half_x, cx + half_x), (cy - half_y, cy + half_y)


def _label_points(
    ax: Axes, scene: Scene, plan: PlannedPoints, q: np.ndarray, refused: np.ndarray
) -> str:
    """Run and point beside each place where the label fits; the words for the title."""
    if plan.labels is None:
        return "no labels"
    p = forward(q[:, 0], q[:, 1], q[:, 2], plan.theta_deg, scene.geometry)
    x, y = np.asarray(p.x_mm, dtype=float), np.asarray(p.y_mm, dtype=float)
    drawn, places = label_places(ax, x, y, plan.labels, refused)
    return f"labels at {drawn} of {places} places"


def _draw_panel(
    ax: Axes,
    rig: Rig,
    scene: Scene,
    plan: PlannedPoints,
    q: np.ndarray,
    refused: np.ndarray,
    norm: Normalize,
    xlim: tuple[float, float],
    ylim: tuple[float, float],
) -> LineCollection | None:
    """One panel: reachable region, walls, parent, poses and paths, within the limits."""
    _draw_reachable(ax, rig, plan.theta_deg, xlim, ylim)
    draw_fixed_parts(ax, scene)
    lines = None
    if len(q):
        _draw_poses(ax, scene, q, plan.theta_deg, refused)
        lines, ends, home_xy = _draw_paths(ax, scene, plan, refused, norm)
        ax.scatter(ends[~refused, 0], ends[~refused, 1], s=9, color="black", zorder=7)
        ax.scatter(
            ends[refused, 0],
            ends[refused, 1],
            s=90,
            marker="X",
            color="#d62728",
            edgecolor="white",
            linewidth=0.8,
            zorder=8,
        )
        if home_xy is not None:
            ax.scatter(*home_xy, s=80, marker="s", color="white", edgecolor="black", zorder=8)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm], downstream →  (model frame: origin at P_M at rest)")
    ax.set_ylabel("y [mm], up")
    ax.grid(True, color="0.9", linewidth=0.5, zorder=0)
    return lines


def _legend(theta_deg: float, n_bad: int) -> list[Artist]:
    return [
        Patch(facecolor="0.75", edgecolor="0.3", hatch="///", label="test-section walls"),
        Patch(facecolor="#c9b79c", edgecolor="#6b5a3e", label="parent body"),
        Patch(
            facecolor="#9ecae1",
            alpha=0.5,
            edgecolor="#3182bd",
            linestyle="--",
            label=f"reachable P_M (any alpha, theta={theta_deg:g} deg)",
        ),
        Line2D([], [], color="0.25", linewidth=0.8, label="store and sting at a planned point"),
        Line2D([], [], color="#3b528b", linewidth=1.8, label="path of P_M along every leg"),
        Line2D(
            [],
            [],
            marker="X",
            color="#d62728",
            linestyle=":",
            markersize=9,
            label=f"refused point and its move, never made ({n_bad})",
        ),
        Line2D(
            [],
            [],
            marker="s",
            color="white",
            markeredgecolor="black",
            linestyle="none",
            label="start and end (park)",
        ),
    ]

"""The PNG plots of `cts analyze`: errors per point, the X-Y plane, potentiometer traces.

Each function takes the DataFrames of `load` (and the rig for the outline),
draws one figure with Agg and writes one PNG. They compute nothing the
summary does not: the points drawn are the final measurements (stats.final_mask).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle

from campaign.planning import (
    draw_fixed_parts,  # the test section and parent, drawn one way only )
    label_places,
)
from cts_core.rig import Rig
from cts_core.scene import scene_for

_AXIS_COLOURS = {"dx": "#1f77b4", "dyf": "#ff7f0e", "dym": "#2ca02c"}
# The two Y movers often move together (alpha 0): dyf is drawn broad and pale, dym thin and
# dashed on top of it, so that neither hides the other.
_TRACE_STYLES: dict[str, dict[str, object]] = {
    "dx": {"linewidth": 1.2},
    "dyf": {"linewidth": 3.4, "alpha": 0.5},
    "dym": {"linewidth": 1.2, "linestyle": (0, (4, 2))},
}
_BAD = "#d62728"
_BAND = "#2ca02c"
# One colour convention with the envelope's clearance bar (campaign.planning.envelope_plot):
# viridis, dark is close (here: to the commanded point), bright is far.
ERROR_CMAP = colormaps["viridis"]


def _run_separators(ax: Axes, runs: list[str], label: bool) -> None:
    """Vertical lines between runs, and the run names on top of the first panel."""
    starts = [k for k in range(len(runs)) if k == 0 or runs[k] != runs[k - 1]]
    for k in starts[1:]:
        ax.axvline(k + 0.5, color="0.6", linewidth=0.7, linestyle=":")
    if label:
        ends = [*starts[1:], len(runs)]
        for s, e in zip(starts, ends, strict=True):
            ax.annotate(
                runs[s],
                ((s + e + 1) / 2, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                rotation=20 if len(starts) > 6 else 0,
            )


def _band(ax: Axes, n: np.ndarray, low: np.ndarray, high: np.ndarray, label: str) -> None:
    if np.all(np.isnan(high)):
        return
    ax.fill_between(n, low, high, step="mid", color=_BAND, alpha=0.15, linewidth=0, label=label)
    ax.step(n, high, where="mid", color=_BAND, linewidth=0.8)
    ax.step(n, low, where="mid", color=_BAND, linewidth=0.8)


def _tolerances(final: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    nan = np.full(len(final), np.nan)
    pos = (
        final["tolerance_position_mm"].to_numpy(float) if "tolerance_position_mm" in final else nan
    )
    alpha = final["tolerance_alpha_deg"].to_numpy(float) if "tolerance_alpha_deg" in final else nan
    return pos, alpha


def plot_errors(final: pd.DataFrame, outside: np.ndarray, out_png: Path, title: str) -> Path:
    """Error of every final measurement, per axis and for the pose, with the tolerance band."""
    n = np.arange(1, len(final) + 1)
    runs = final["run"].tolist()
    tol_pos, tol_alpha = _tolerances(final)
    fig = Figure(figsize=(12, 13), dpi=100)  # savefig renders with Agg: no pyplot
    axes = fig.subplots(5, 1, sharex=True)
    panels = [
        (
            "error_position_mm",
            "position error\nhypot(x, y) [mm]",
            np.zeros_like(tol_pos),
            tol_pos,
            "tolerance (position)",
        ),
        ("error_alpha_deg", "alpha error [deg]", -tol_alpha, tol_alpha, "tolerance (alpha)"),
        ("error_x_mm", "x error [mm]", -tol_pos, tol_pos, "± position tolerance"),
        ("error_y_mm", "y error [mm]", -tol_pos, tol_pos, "± position tolerance"),
    ]
    for ax, (column, ylabel, low, high, band) in zip(axes, panels, strict=False):
        values = final[column].to_numpy(float)
        _band(ax, n, low, high, band)
        ax.plot(n, values, color="0.2", linewidth=0.6, marker="o", markersize=3, label="error")
        if outside.any():
            ax.scatter(
                n[outside], values[outside], s=40, color=_BAD, zorder=5, label="outside tolerance"
            )
        ax.axhline(0, color="0.4", linewidth=0.6)
        ax.set_ylabel(ylabel)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    movers = axes[4]
    for axis, colour in _AXIS_COLOURS.items():
        movers.plot(
            n,
            final[f"error_{axis}_mm"].to_numpy(float),
            color=colour,
            linewidth=0.7,
            marker=".",
            markersize=4,
            label=f"{axis}",
        )
    movers.axhline(0, color="0.4", linewidth=0.6)
    movers.set_ylabel("mover error [mm]")
    movers.legend(
        loc="best",
        fontsize=8,
        ncol=3,
        title="no tolerance per mover: the matrix sets it on the pose",
        title_fontsize=7,
    )
    for k, ax in enumerate(axes):
        _run_separators(ax, runs, label=k == 0)
        ax.grid(True, color="0.9", linewidth=0.5)
    movers.set_xlabel("accepted point, in campaign order (final measurement of each point)")
    movers.set_xlim(0.5, len(final) + 0.5)
    fig.suptitle(
        f"{title}\nerror = measured - commanded, {len(final)} accepted points, "
        f"{int(outside.sum())} outside tolerance",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(out_png)
    return out_png


def _gain(final: pd.DataFrame, span_mm: float) -> float:
    """A 1-2-5 magnification that makes the largest error vector about 8 % of the plot."""
    largest = float(np.nanmax(final["error_position_mm"].to_numpy(float), initial=0.0))
    if largest <= 0:
        return 1.0
    raw = 0.08 * span_mm / largest
    decade = 10 ** np.floor(np.log10(raw))
    return float(max(m * decade for m in (1, 2, 5) if m * decade <= raw))


def _zoom_extent(x: np.ndarray, y: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """The zoomed panel's limits: every point with a margin, at least 40 by 30 mm (as the
    envelope's zoomed panel)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if not x.size:
        return (-20.0, 20.0), (-15.0, 15.0)
    cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
    half_x = max(20.0, 0.6 * float(np.ptp(x)))
    half_y = max(15.0, 0.6 * float(np.ptp(y)))
    return (cx - half_x, cx + half_x), (cy - half_y, cy + half_y)


def _error_norm(final: pd.DataFrame) -> Normalize:
    """One scale for the colour of the position error on every panel: 0 (dark, close to the
    commanded point) to the largest tolerance or error (bright, far)."""
    tol, _ = _tolerances(final)
    err = final["error_position_mm"].to_numpy(float)
    top = float(np.nanmax(np.r_[tol, err, 1e-6]))
    return Normalize(vmin=0.0, vmax=top)


def _draw_points(
    ax: Axes, final: pd.DataFrame, outside: np.ndarray, gain: float, norm: Normalize
) -> ScalarMappable:
    cx, cy = final["commanded_x_mm"].to_numpy(float), final["commanded_y_mm"].to_numpy(float)
    mx, my = final["measured_x_mm"].to_numpy(float), final["measured_y_mm"].to_numpy(float)
    err = final["error_position_mm"].to_numpy(float)
    colours = ERROR_CMAP(norm(err))
    ax.scatter(cx, cy, s=30, facecolor="none", edgecolor="black", linewidth=0.8, zorder=6)
    ax.quiver(
        cx,
        cy,
        (mx - cx) * gain,
        (my - cy) * gain,
        angles="xy",
        scale_units="xy",
        scale=1,
        color=colours,
        width=0.0025,
        zorder=8,
    )
    ax.scatter(mx, my, s=16, marker="o", c=colours, edgecolor="none", zorder=7)
    if outside.any():
        ax.scatter(
            mx[outside],
            my[outside],
            s=60,
            facecolor="none",
            edgecolor=_BAD,
            linewidth=1.4,
            zorder=9,
        )
    return ScalarMappable(norm=norm, cmap=ERROR_CMAP)


def plot_xy(
    final: pd.DataFrame, outside: np.ndarray, rig: Rig | None, out_png: Path, title: str
) -> Path:
    """Commanded and measured P_M over the test section and parent, error vectors magnified;
    beside it the same at the extent of the points, labelled run/index, and the error plane
    (x error against y error) with the tolerance circles. The colour of a point is its
    position error, on one scale (viridis: dark is close to the commanded point, as dark is
    close on the envelope's clearance bar)."""
    fig = Figure(figsize=(20, 6.2), dpi=100)  # savefig renders with Agg: no pyplot
    ax, zoom, err = fig.subplots(1, 3, gridspec_kw={"width_ratios": [2.1, 1.25, 1]})
    cx, cy = final["commanded_x_mm"].to_numpy(float), final["commanded_y_mm"].to_numpy(float)
    mx, my = final["measured_x_mm"].to_numpy(float), final["measured_y_mm"].to_numpy(float)
    zx, zy = _zoom_extent(np.r_[cx, mx], np.r_[cy, my])
    if rig is not None:
        scene = scene_for(rig)
        s = scene.model.section
        for panel in (ax, zoom):
            draw_fixed_parts(panel, scene)
        ax.set_xlim(s.upstream_x_mm - 60, s.downstream_x_mm + 260)
        ax.set_ylim(s.floor_y_mm - 40, s.ceiling_y_mm + s.upper_wall_thickness_mm + 110)
        span = s.length_mm
    else:
        span = max(float(np.ptp(cx)) if len(cx) else 1.0, 1.0)
    norm = _error_norm(final)
    gain = _gain(final, span)
    _draw_points(ax, final, outside, gain, norm)
    zoom_gain = _gain(final, zx[1] - zx[0])
    mappable = _draw_points(zoom, final, outside, zoom_gain, norm)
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
    ax.add_patch(box)
    zoom.set_xlim(*zx)
    zoom.set_ylim(*zy)
    for panel in (ax, zoom):
        panel.set_aspect("equal")
        panel.set_xlabel("x [mm], downstream →  (model frame: origin at P_M at rest)")
        panel.grid(True, color="0.9", linewidth=0.5, zorder=0)
    ax.set_ylabel("y [mm], up")
    handles: list[Artist] = [
        Line2D(
            [],
            [],
            marker="o",
            markerfacecolor="none",
            markeredgecolor="black",
            linestyle="none",
            label="commanded P_M",
        ),
        Line2D(
            [],
            [],
            marker="o",
            color=ERROR_CMAP(0.2),
            linestyle="none",
            label="measured P_M (colour: position error)",
        ),
        Line2D(
            [],
            [],
            color=ERROR_CMAP(0.2),
            label=f"error vector × {gain:g} (zoomed: × {zoom_gain:g})",
        ),
        Line2D(
            [],
            [],
            marker="o",
            markerfacecolor="none",
            markeredgecolor=_BAD,
            linestyle="none",
            label="outside tolerance",
        ),
    ]
    if rig is not None:
        handles += [
            Patch(facecolor="0.75", edgecolor="0.3", hatch="///", label="test-section walls"),
            Patch(facecolor="#c9b79c", edgecolor="#6b5a3e", label="parent body"),
        ]
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.2),  # below the axis label
        ncol=3,
        fontsize=8,
        frameon=False,
    )
    ax.set_title("commanded and measured pose in the X-Y plane", fontsize=10)
    _error_plane(err, final, outside, norm)
    bar = fig.colorbar(mappable, ax=[zoom, err], fraction=0.03, pad=0.02, shrink=0.8)
    bar.set_label("position error [mm]: dark is close, bright is far")
    fig.suptitle(title, fontsize=11)
    # Once the layout is final: the labels are placed on the drawn figure.
    names = [f"{r}/{i}" for r, i in zip(final["run"], final["index"], strict=True)]
    drawn, places = label_places(zoom, mx, my, names, outside)
    zoom.set_title(
        f"the points, zoomed (dashed box at left): {zx[1] - zx[0]:.0f} mm wide\n"
        f"labels at {drawn} of {places} places",
        fontsize=10,
    )
    fig.savefig(out_png, bbox_inches="tight")
    return out_png


def _error_plane(ax: Axes, final: pd.DataFrame, outside: np.ndarray, norm: Normalize) -> None:
    ex, ey = final["error_x_mm"].to_numpy(float), final["error_y_mm"].to_numpy(float)
    tol_pos, _ = _tolerances(final)
    for tol in sorted({float(t) for t in tol_pos if np.isfinite(t)}):
        ax.add_patch(
            Circle(
                (0, 0),
                tol,
                fill=False,
                color=_BAND,
                linewidth=1.2,
                label=f"position tolerance {tol:g} mm",
            )
        )
    colours = ERROR_CMAP(norm(final["error_position_mm"].to_numpy(float)))
    ax.scatter(ex, ey, s=16, c=colours, edgecolor="none", label="accepted point")
    if outside.any():
        ax.scatter(
            ex[outside],
            ey[outside],
            s=60,
            facecolor="none",
            edgecolor=_BAD,
            linewidth=1.4,
            label="outside tolerance",
        )
    reach = max(float(np.nanmax(np.abs(np.r_[ex, ey, tol_pos]), initial=0.0)), 1e-6) * 1.15
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.axhline(0, color="0.5", linewidth=0.6)
    ax.axvline(0, color="0.5", linewidth=0.6)
    ax.set_xlabel("x error [mm] (measured - commanded)")
    ax.set_ylabel("y error [mm]")
    ax.set_title("position error of every accepted point", fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, color="0.9", linewidth=0.5)


def _signed(value: float) -> str:
    """+0.0043, never -0.0000."""
    return f"{round(float(value), 4) + 0.0:+.4f}"


def rig_times_s(phases: np.ndarray, move_s: float, settle_s: float) -> np.ndarray:
    """Each sample's time on the rig's clock from the attempt's start: the runner samples
    at a fixed period of the rig's clock (a move's first sample one period after it is
    sent, its last the one that shows it ended; a settle's first at its start, its last at
    its end), so the move samples spread over the logged `move_s` and the settle samples
    over `settle_s`. The host's times would show a simulator's scaled clock instead."""
    t = np.full(len(phases), np.nan)
    move, settle = phases == "move", phases == "settle"
    n_move, n_settle = int(move.sum()), int(settle.sum())
    if n_move:
        t[move] = np.arange(1, n_move + 1) * (move_s / n_move)
    if n_settle:
        step = settle_s / (n_settle - 1) if n_settle > 1 else 0.0
        t[settle] = move_s + np.arange(n_settle) * step
    return t


def plot_traces(samples: pd.DataFrame, row: pd.Series, out_png: Path, title: str) -> Path:
    """The potentiometer traces of one attempt (move, then settle) against its commanded
    mover targets, on the rig's clock; below, the settle phase on its own time axis, as the
    deviation from the target (a 1 s settle after a 49 s move is otherwise a sliver)."""
    same = [samples[k] == row[k] for k in ("session", "run", "index", "attempt")]
    mine = samples[same[0] & same[1] & same[2] & same[3]]
    mine = mine[mine["phase"].isin(["move", "settle"])]
    fig = Figure(figsize=(12, 8), dpi=100)  # savefig renders with Agg: no pyplot
    top, low = fig.subplots(2, 1)
    if len(mine) == 0:
        top.text(
            0.5, 0.5, "no samples of this attempt in the log", ha="center", transform=top.transAxes
        )
    move_s, settle_s = float(row["move_s"]), float(row["settle_s"])
    t = rig_times_s(mine["phase"].to_numpy(), move_s, settle_s)
    settle = (mine["phase"] == "settle").to_numpy()
    t_settle = t[settle] - move_s
    if settle.any():
        top.axvspan(t[settle][0], t[settle][-1], color="0.92", zorder=0)
    for axis, colour in _AXIS_COLOURS.items():
        values = mine[f"{axis}_mm"].to_numpy(float)
        target = float(row[f"commanded_{axis}_mm"])
        style = _TRACE_STYLES[axis]
        top.plot(t, values, color=colour, label=f"{axis} potentiometer", **style)
        top.axhline(target, color=colour, linewidth=0.8, linestyle=":")
        measured = _signed(row[f"measured_{axis}_mm"] - target)
        low.plot(
            t_settle,
            values[settle] - target,
            color=colour,
            marker=".",
            markersize=4,
            label=f"{axis}: measured {measured} mm",
            **style,
        )
    handles = top.get_legend_handles_labels()[0] + [
        Line2D([], [], color="0.3", linestyle=":", label="commanded target (dotted)"),
        Patch(color="0.92", label="settle phase (grey; drawn below on its own time axis)"),
    ]
    top.legend(handles=handles, loc="best", fontsize=8, ncol=2)
    top.set_ylabel("mover position [mm]")
    low.axhline(0, color="0.4", linewidth=0.6)
    low.set_ylabel("settle: potentiometer - target [mm]")
    clock = "the rig's clock: the samples at the runner's fixed period over the logged times"
    top.set_xlabel(f"time since the attempt's first move was sent [s] ({clock})")
    low.set_xlabel(f"time since the settle phase began [s] ({clock})")
    low.legend(
        loc="best", fontsize=8, title="measured = median of the second half", title_fontsize=7
    )
    for ax in (top, low):
        ax.grid(True, color="0.9", linewidth=0.5)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(out_png)
    return out_png


MAX_VALUE_ROWS = 6
_POSE_AXES = (("x_mm", "x [mm]"), ("y_mm", "y [mm]"), ("alpha_deg", "alpha [deg]"))


def plot_acquisition(final: pd.DataFrame, out_png: Path, title: str) -> Path:
    """Each value the DAQ returned (a row, the first six) against the commanded pose (x, y,
    alpha: the columns), at the final measurement of every point; one colour per run. The
    commanded pose, not the measured one: a measured alpha scatters by a thousandth of a
    degree around the commanded, which on an axis of its own is only noise."""
    names = [c for c in final.columns if c.startswith("value_")][:MAX_VALUE_ROWS]
    runs = list(dict.fromkeys(final["run"].tolist()))
    colours = {run: f"C{k % 10}" for k, run in enumerate(runs)}
    fig = Figure(figsize=(13, 2.3 * len(names) + 1.2), dpi=100)  # Agg on savefig: no pyplot
    axes = fig.subplots(len(names), 3, sharex="col", squeeze=False)
    for r, name in enumerate(names):
        values = final[name].to_numpy(float)
        for c, (axis, label) in enumerate(_POSE_AXES):
            ax = axes[r][c]
            pose = final[f"commanded_{axis}"].to_numpy(float)
            for run in runs:
                mine = (final["run"] == run).to_numpy()
                ax.scatter(pose[mine], values[mine], s=18, color=colours[run], label=run)
            ax.grid(True, color="0.9", linewidth=0.5)
            if c == 0:
                ax.set_ylabel(name.removeprefix("value_"), fontsize=9)
            if r == len(names) - 1:
                ax.set_xlabel(f"commanded {label}")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=8, title="run", title_fontsize=8)
    more = len([c for c in final.columns if c.startswith("value_")]) - len(names)
    note = f" (first {len(names)} values; {more} more in points.csv)" if more > 0 else ""
    fig.suptitle(
        f"{title}\n{len(final)} accepted points, value against each pose axis{note}", fontsize=11
    )
    fig.tight_layout(rect=(0, 0, 0.93, 1))
    fig.savefig(out_png)
    return out_png

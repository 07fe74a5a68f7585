"""The pictures of a captive trajectory: full scale against time and beside the parent, and
the model-scale path on the collision envelope."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from campaign.analysis.trajectory import Flown
from campaign.planning import draw_fixed_parts
from cts_core.clearance import store_vertices
from cts_core.rig import Rig
from cts_core.scene import Scene, scene_for
from cts_core.trajectory import State, model_pose

FLOWN = "#1f77b4"
PREDICTED = "#ff7f0e"
COMMANDED = "#ff7f0e"
OUTLINES = 8  # store outlines along a path


def _state(row: pd.Series) -> State:
    return State(
        float(row["t_s"]),
        float(row["x_m"]),
        float(row["z_m"]),
        math.radians(float(row["theta_deg"])),
        float(row["u_m_s"]),
        float(row["w_m_s"]),
        math.radians(float(row["q_deg_s"])),
    )


def _against_time(axes: list[Axes], flown: Flown) -> None:
    s = flown.states
    for ax, column, label in zip(
        axes,
        ("x_m", "z_m", "theta_deg"),
        ("x (m, downstream)", "z (m, up)", "pitch θ (deg, nose-up)"),
        strict=True,
    ):
        ax.plot(s["t_s"], s[column], color=FLOWN, marker=".", markersize=3, label="flown")
        if f"predicted_{column}" in s and flown.trajectory is not None:
            p = flown.trajectory.prediction
            ax.plot(
                [r.t_s for r in p],
                [getattr(r, column) for r in p],
                color=PREDICTED,
                linestyle="--",
                label="prediction",
            )
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)


def _coefficients(ax: Axes, flown: Flown) -> None:
    """The coefficients the balance gave at every rig pose (each stage's too), against the
    full-scale time of the state they were measured for: what drove the trajectory."""
    s = flown.steps.dropna(subset=["cn"])
    for column, label, style in (("cn", "C_N", "-"), ("ca", "C_A", "--"), ("cm", "C_m", ":")):
        ax.plot(s["t_s"], s[column], linestyle=style, marker=".", markersize=3, label=label)
    ax.set_ylabel("coefficients\n(body axes, balance centre)")
    ax.set_xlabel("full-scale time t (s)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncols=3)


def _beside_parent(ax: Axes, flown: Flown, scene: Scene | None) -> None:
    """The full-scale path of the balance centre (metres, the tunnel's axes about the
    model frame's origin, scaled up) beside the parent, the store drawn along it at its
    pitch."""
    t = flown.trajectory
    if t is None:
        ax.text(0.5, 0.5, "the plan could not be rebuilt", ha="center", transform=ax.transAxes)
        return
    k = 1.0 / (1000.0 * t.model.scale)  # model mm -> full-scale m
    poses = [model_pose(t.model, t.carriage, _state(r)) for _, r in flown.states.iterrows()]
    x = np.array([p.x_mm for p in poses]) * k
    y = np.array([p.y_mm for p in poses]) * k
    if scene is not None:
        for body in scene.fixed[2:]:
            ax.add_patch(
                Polygon(body.vertices_mm * k, closed=True, facecolor="#c9b79c", edgecolor="#6b5a3e")
            )
        picks = np.unique(np.linspace(0, len(poses) - 1, min(len(poses), OUTLINES)).astype(int))
        pm = np.column_stack([x[picks] / k, y[picks] / k])
        theta = flown.states["theta_deg"].to_numpy()[picks]
        for outline in store_vertices(scene, pm, theta):
            ax.add_patch(Polygon(outline * k, closed=True, fill=False, edgecolor="0.3", lw=0.8))
    ax.plot(x, y, color=FLOWN, marker=".", markersize=3, label="balance centre, flown")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x full scale (m, downstream)")
    ax.set_ylabel("height full scale (m)")
    ax.set_title("beside the parent (full scale; the store at its pitch)", fontsize=9)
    ax.grid(alpha=0.3)


def plot_trajectory(flown: Flown, rig: Rig | None, out_png: Path, title: str) -> Path:
    """x, z and theta against t (with the prediction, if any), the balance's coefficients
    at every rig pose, and the path beside the parent."""
    fig = Figure(figsize=(13, 10), layout="constrained")
    grid = fig.add_gridspec(4, 2, width_ratios=(1, 1.2))
    axes = [fig.add_subplot(grid[i, 0]) for i in range(4)]
    for ax in axes[:-1]:
        ax.sharex(axes[-1])
    _against_time(axes[:3], flown)
    _coefficients(axes[3], flown)
    scene = scene_for(rig) if rig is not None and rig.collision is not None else None
    _beside_parent(fig.add_subplot(grid[:, 1]), flown, scene)
    fig.suptitle(f"{title}\n{flown.ended or 'not ended (interrupted)'}", fontsize=10)
    fig.savefig(out_png, dpi=110)
    return out_png


def _path_on_envelope(ax: Axes, flown: Flown, scene: Scene | None) -> None:
    s = flown.steps
    if scene is not None:
        draw_fixed_parts(ax, scene)
        measured = s.dropna(subset=["measured_x_mm"])
        if len(measured):
            picks = np.unique(np.linspace(0, len(measured) - 1, OUTLINES).astype(int))
            rows = measured.iloc[picks]
            pm = rows[["measured_x_mm", "measured_y_mm"]].to_numpy()
            for outline in store_vertices(scene, pm, rows["measured_alpha_deg"].to_numpy()):
                ax.add_patch(Polygon(outline, closed=True, fill=False, edgecolor="0.3", lw=0.8))
    ax.plot(
        s["commanded_x_mm"], s["commanded_y_mm"], color=COMMANDED, linestyle="--", label="commanded"
    )
    ax.plot(
        s["measured_x_mm"],
        s["measured_y_mm"],
        color=FLOWN,
        marker=".",
        markersize=3,
        label="measured",
    )
    ax.set_xlabel("x (mm, model frame, downstream)")
    ax.set_ylabel("y (mm, up)")
    ax.grid(alpha=0.3)


def plot_trajectory_envelope(flown: Flown, rig: Rig | None, out_png: Path, title: str) -> Path:
    """The model-scale path, commanded and measured, on the test section and the parent;
    beside it the same at the extent of the path and the store."""
    fig = Figure(figsize=(15, 6), layout="constrained")
    whole, near = fig.subplots(1, 2, width_ratios=(1.6, 1))
    scene = scene_for(rig) if rig is not None and rig.collision is not None else None
    for ax in (whole, near):
        _path_on_envelope(ax, flown, scene)
    whole.set_aspect("equal", adjustable="datalim")
    near.set_aspect("equal", adjustable="box")  # its limits are the path's: the box gives
    s = flown.steps.dropna(subset=["commanded_x_mm"])
    if len(s):
        x, y = s["commanded_x_mm"], s["commanded_y_mm"]
        # The store reaches 120 mm ahead of P_M and 30 mm aft: room for it in the view.
        near.set_xlim(float(x.min()) - 140.0, float(x.max()) + 50.0)
        near.set_ylim(float(y.min()) - 30.0, float(y.max()) + 50.0)
    whole.legend(loc="best", fontsize=8)
    near.set_title("near the path", fontsize=9)
    fig.suptitle(f"{title}\n{flown.ended or 'not ended (interrupted)'}", fontsize=10)
    fig.savefig(out_png, dpi=110)
    return out_png

"""The calibration's pictures: PNG via matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from campaign.calibration.pots import AxisSweep


def save_png(fig: Figure, path: Path, replace: bool) -> None:
    """The figure as a PNG, written whole (campaign.files: never over a file unasked)."""
    import io

    from campaign.files import write_whole

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    write_whole(path, buffer.getvalue(), replace=replace)


def draw_pot_residuals(sweeps: list[AxisSweep], path: Path, replace: bool = False) -> None:
    """One panel per axis: the straight line's residual (mm) at each position, by direction
    (the INL); the linearity table's correction through them, and what it leaves."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.5, 2.8 * len(sweeps) + 0.6), layout="constrained")
    axes = fig.subplots(len(sweeps), 1, squeeze=False)[:, 0]
    for ax, sweep in zip(axes, sweeps, strict=True):
        fit = sweep.fit
        assert fit is not None
        x = np.array(sweep.position_mm)
        d = np.array(sweep.direction)
        # The residual of each direction around its own line (backlash taken out).
        for direction, style, label in ((1, "o-", "moving +"), (-1, "s--", "moving -")):
            k = d == direction
            order = np.argsort(x[k])
            ax.plot(x[k][order], fit.residual_mm[k][order], style, ms=4, label=label)
        sigma = fit.noise_counts / abs(fit.counts_per_mm)
        ax.axhspan(-sigma, sigma, color="0.85", label="noise ±1σ (one sample)")
        ax.axhline(0.0, color="0.4", lw=0.8)
        left = ""
        table = sweep.linearity
        if table is not None:  # the correction it writes, and what is left after it
            b, a = fit.counts_per_mm, fit.counts_at_zero
            counts = np.linspace(*table.range_counts, 600)
            inl = np.array([table.inl_at(c) for c in counts])
            ax.plot((counts - inl - a) / b, inl / b, "-", color="k", lw=0.8, label="correction")
            after = fit.residual_mm - np.array([table.inl_at(c) for c in sweep.counts_mean]) / b
            ax.plot(x, after, "x", color="tab:red", ms=3, label="left after it")
            left = f"; left after the table: {np.sqrt(np.mean(after**2)):.4f} mm RMS"
        ax.set_title(
            f"{sweep.axis}: {fit.counts_per_mm:.3f} counts/mm, {fit.counts_at_zero:.1f} at 0; "
            f"backlash {fit.backlash_mm:.4f} mm\nINL max {fit.inl_max_mm:.4f}, "
            f"RMS {fit.inl_rms_mm:.4f} mm{left}",
            fontsize=8,
        )
        ax.set_xlabel(f"{sweep.axis} position from the step counts (mm)")
        ax.set_ylabel("residual (mm)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the data
    save_png(fig, path, replace)


def pose_labels(pose: np.ndarray, theta_deg: np.ndarray) -> list[str]:
    """Each measurement named by its pose, `x 20 y -30 a 2 th 0` (mm, deg; as measured)."""
    rows = np.asarray(pose, dtype=float).reshape(-1, 3)
    return [
        f"x {x:.0f} y {y:.0f} a {a:.0f} th {t:g}"
        for (x, y, a), t in zip(rows, np.asarray(theta_deg, dtype=float).reshape(-1), strict=True)
    ]


def draw_geometry_residuals(
    before: np.ndarray, after: np.ndarray, labels: list[str], path: Path, replace: bool = False
) -> None:
    """Pose residuals per measurement before and after the geometry fit; each measurement
    named by its pose (`labels`, from `pose_labels`; numbered where none are given)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(8.0, 0.22 * len(before) + 2.0), 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    n = np.arange(len(before))
    for k, (ax, unit) in enumerate(zip(axes, ("x (mm)", "y (mm)", "alpha (deg)"), strict=True)):
        ax.plot(n, before[:, k], "o", ms=3, color="tab:red", label="before (rig file)")
        ax.plot(n, after[:, k], "o", ms=3, color="tab:blue", label="after (fitted)")
        ax.axhline(0.0, color="0.4", lw=0.8)
        ax.set_ylabel(f"residual {unit}")
        ax.set_yscale("symlog", linthresh=0.01 if k < 2 else 0.002)
        top = 1.5 * float(max(np.abs(before[:, k]).max(), np.abs(after[:, k]).max(), 1e-3))
        ax.set_ylim(-top, top)
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title("measured minus model pose per measurement", fontsize=9)
    if labels:
        axes[-1].set_xlabel("measurement, by its pose (x, y mm; a = alpha, th = theta deg)")
        axes[-1].set_xticks(n, labels, rotation=90, fontsize=6)
    else:
        axes[-1].set_xlabel("measurement")
        axes[-1].set_xticks(n[:: max(1, len(n) // 15)])
    save_png(fig, path, replace)

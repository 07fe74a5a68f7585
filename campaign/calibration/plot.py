"""The calibration's pictures: PNG via matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from campaign.calibration.pots import AxisSweep


def draw_pot_residuals(sweeps: list[AxisSweep], path: Path) -> None:
    """One panel per axis: the fit's residual (mm) at each position, by direction."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 2.6 * len(sweeps) + 0.6), layout="constrained")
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
        ax.set_title(
            f"{sweep.axis}: {fit.counts_per_mm:.3f} counts/mm, {fit.counts_at_zero:.1f} at 0; "
            f"backlash {fit.backlash_mm:.4f} mm; INL max {fit.inl_max_mm:.4f}, "
            f"RMS {fit.inl_rms_mm:.4f} mm",
            fontsize=9,
        )
        ax.set_xlabel(f"{sweep.axis} position from the step counts (mm)")
        ax.set_ylabel("residual (mm)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.savefig(path, dpi=110)


def pose_labels(pose: np.ndarray, theta_deg: np.ndarray) -> list[str]:
    """Each measurement named by its pose, `x 20 y -30 a 2 th 0` (mm, deg; as measured)."""
    rows = np.asarray(pose, dtype=float).reshape(-1, 3)
    return [
        f"x {x:.0f} y {y:.0f} a {a:.0f} th {t:g}"
        for (x, y, a), t in zip(rows, np.asarray(theta_deg, dtype=float).reshape(-1), strict=True)
    ]


def draw_geometry_residuals(
    before: np.ndarray, after: np.ndarray, labels: list[str], path: Path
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
    fig.savefig(path, dpi=110)

"""The files of `cts analyze --out DIR`: tables, summary, plots and the report."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from campaign.analysis.load import CampaignData
from campaign.analysis.plots import plot_acquisition, plot_errors, plot_traces, plot_xy
from campaign.analysis.report import write_report
from campaign.analysis.stats import Summary, final_mask
from campaign.analysis.trajectory import Flown
from campaign.analysis.trajectory_plots import plot_trajectory, plot_trajectory_envelope
from campaign.analysis.truth import verdict_of
from cts_core.kinematics import MOVER_FIELDS_MM

POINT_KEYS = (
    "session",
    "log_time_ns",
    "t_s",
    "run",
    "index",
    "repeat",
    "point",
    "attempt",
    "decision",
    "mach",
    "pressure_bar",
    "theta_deg",
)
POSE_FIELDS = ("x_mm", "y_mm", "alpha_deg", *MOVER_FIELDS_MM)
POINT_TAIL = (
    "error_position_mm",
    "in_tolerance",
    "verdict",
    "uncertainty_x_mm",
    "uncertainty_y_mm",
    "uncertainty_alpha_deg",
    "uncertainty_position_mm",
    "uncorrected_axes",
    "tolerance_position_mm",
    "tolerance_alpha_deg",
    "move_s",
    "planned_move_s",
    "settle_s",
    "planned_settle_s",
    "final",
    "note",
    "operator",
    "reason",
    "retry",
)
# The simulator's truth (campaign.analysis.truth).
TRUTH_PREFIXES = ("true_", "truth_error_", "measurement_error_")


@dataclass(frozen=True)
class Written:
    files: list[Path]
    plots: dict[str, Path]  # title -> PNG
    report: Path


def points_table(data: CampaignData) -> pd.DataFrame:
    """One row per decision: keys, then commanded / measured / error of each quantity side by
    side, then the verdicts and times. `final` marks the rows the statistics count."""
    p = data.points.assign(final=final_mask(data.points) if len(data.points) else False)
    # One type a column: the verdict as text, in_tolerance true or false only when decided.
    p["verdict"] = p["in_tolerance"].map(verdict_of).replace("none", "")
    p["in_tolerance"] = p["verdict"].map({"in": True, "out": False}).astype("boolean")
    side_by_side = [
        f"{kind}_{f}" for f in POSE_FIELDS for kind in ("commanded", "measured", "error")
    ]
    # The simulator's truth, and the kinds of step's columns, joined per attempt.
    truth = [c for c in p.columns if c.startswith(TRUTH_PREFIXES)]
    columns = [*POINT_KEYS, *side_by_side, *POINT_TAIL, *truth, *data.step_columns]
    return p[[c for c in columns if c in p.columns]]


def _worst_attempt(table: pd.DataFrame) -> pd.Series | None:
    final = table[table["final"]]
    if not len(final):
        return None
    # pandas-stubs type idxmax's label as Hashable, which no .loc overload takes; it is a label.
    worst: pd.Series = final.loc[final["error_position_mm"].idxmax()]  # type: ignore[call-overload]
    return worst


def _attempt_move_s(commands: pd.DataFrame, row: pd.Series) -> float:
    """The rig's motion time of one attempt: every leg it moved (its /cts/command records)."""
    if not len(commands):
        return 0.0
    keys = ("session", "run", "index", "attempt")
    mine = np.logical_and.reduce([commands[k] == row[k] for k in keys if k in commands])
    return float(commands.loc[mine, "move_s"].sum())


def _outside(final: pd.DataFrame, summary: Summary) -> np.ndarray:
    keys = {(o.run, o.index) for o in summary.out_of_tolerance}
    return np.array(
        [(r, i) in keys for r, i in zip(final["run"], final["index"], strict=True)], dtype=bool
    )


def write_plots(
    data: CampaignData, summary: Summary, table: pd.DataFrame, out: Path
) -> dict[str, Path]:
    final = table[table["final"]]
    outside = _outside(final, summary)
    name = data.campaign
    flown = {(f.run, f.index) for f in data.trajectories}  # the points that are trajectories
    plots = {
        "Error per point": plot_errors(
            final, outside, out / "errors.png", f"{name}: error per point"
        ),
        "X-Y plane": plot_xy(
            final, outside, data.rig, out / "xy.png", f"{name}: commanded versus measured pose"
        ),
    }
    worst = _worst_attempt(table)
    if worst is not None:
        what = f"attempt {worst['attempt']}"
        if (worst["run"], worst["index"]) in flown:
            # A trajectory's decision holds the move time of all its rig poses: the traces
            # are of its last one, whose legs give its own.
            worst = worst.copy()
            worst["move_s"] = _attempt_move_s(data.commands, worst)
            what = f"the trajectory's last rig pose (attempt {worst['attempt']})"
        title = (
            f"{name}: potentiometer traces of the worst point, run {worst['run']} index "
            f"{worst['index']}, {what} (position error {worst['error_position_mm']:.4f} mm)"
        )
        plots["Potentiometer traces"] = plot_traces(data.samples, worst, out / "traces.png", title)
    # A trajectory's loads are at its every rig pose (trajectory-*.png, trajectory-steps.csv),
    # not in one final measurement: the static points' alone are plotted against the pose.
    static = final[[(r, i) not in flown for r, i in zip(final["run"], final["index"], strict=True)]]
    if any(c.startswith("value_") for c in static.columns) and len(static):
        plots["Acquisition values against the pose"] = plot_acquisition(
            static, out / "acquisition.png", f"{name}: the DAQ's values at the final measurements"
        )
    for f in data.trajectories:
        what = f"run {f.run} point {f.index}"
        plots[f"Trajectory {what}, full scale"] = plot_trajectory(
            f, data.rig, out / f"trajectory-{f.run}-{f.index}.png", f"{name}: trajectory {what}"
        )
        plots[f"Trajectory {what} on the envelope"] = plot_trajectory_envelope(
            f,
            data.rig,
            out / f"trajectory-envelope-{f.run}-{f.index}.png",
            f"{name}: trajectory {what}, model scale",
        )
    return plots


def trajectory_tables(flown: list[Flown]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every trajectory's states, and every rig pose, each row keyed by run and index."""

    def keyed(f: Flown, frame: pd.DataFrame) -> pd.DataFrame:
        return frame.assign(run=f.run, index=f.index)[["run", "index", *frame.columns]]

    states = [keyed(f, f.states) for f in flown]
    steps = [keyed(f, f.steps) for f in flown if len(f.steps)]
    return (
        pd.concat(states, ignore_index=True) if states else pd.DataFrame(),
        pd.concat(steps, ignore_index=True) if steps else pd.DataFrame(),
    )


# Every file `write_all` may write into its folder: none is replaced unasked (--force).
REPORT_FILES = (
    "points.csv",
    "points.parquet",
    "samples.parquet",
    "summary.json",
    "errors.png",
    "xy.png",
    "traces.png",
    "acquisition.png",
    "report.html",
    "trajectory.csv",
    "trajectory.parquet",
    "trajectory-steps.csv",
    "trajectory-steps.parquet",
)
TRAJECTORY_PLOTS = "trajectory-*.png"  # a captive trajectory's, named by its run and index


def report_files(out: Path) -> list[Path]:
    """The files in `out` that `write_all` may write: REPORT_FILES, and the trajectory
    plots there (their names depend on the log, read only after the check)."""
    return [out / n for n in REPORT_FILES] + sorted(out.glob(TRAJECTORY_PLOTS))


def write_all(data: CampaignData, summary: Summary, out: Path) -> Written:
    """points.csv, points.parquet, samples.parquet, summary.json, the PNGs and report.html."""
    out.mkdir(parents=True, exist_ok=True)
    table = points_table(data)
    table.to_csv(out / "points.csv", index=False)
    table.to_parquet(out / "points.parquet", index=False)
    data.samples.to_parquet(out / "samples.parquet", index=False)
    (out / "summary.json").write_text(json.dumps(summary.as_json(), indent=2, allow_nan=False))
    names = ["points.csv", "points.parquet", "samples.parquet", "summary.json"]
    if data.trajectories:
        states, steps = trajectory_tables(data.trajectories)
        for frame, stem in ((states, "trajectory"), (steps, "trajectory-steps")):
            frame.to_csv(out / f"{stem}.csv", index=False)
            frame.to_parquet(out / f"{stem}.parquet", index=False)
            names += [f"{stem}.csv", f"{stem}.parquet"]
    plots = write_plots(data, summary, table, out)
    report = write_report(summary, table, plots, out / "report.html")
    files = [out / n for n in names]
    return Written(files=[*files, *plots.values(), report], plots=plots, report=report)

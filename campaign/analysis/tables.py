"""The summary as titled tables of text, shared by the terminal and the HTML report."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from campaign.analysis.stats import Summary
from campaign.output import duration

_LABELS = {
    "dx_mm": "dx [mm]",
    "dyf_mm": "dyf [mm]",
    "dym_mm": "dym [mm]",
    "x_mm": "x [mm]",
    "y_mm": "y [mm]",
    "alpha_deg": "alpha [deg]",
    "position_mm": "position hypot(x, y) [mm]",
}


@dataclass(frozen=True)
class TextTable:
    title: str
    columns: tuple[str, ...]
    rows: Sequence[tuple[str, ...]]
    note: str = ""


def num(value: float | None, digits: int = 5) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def headline(s: Summary) -> list[str]:
    """The lines a person reads first: what was read, and how it ended."""
    lines = [f"campaign '{s.campaign}': {len(s.logs)} log(s)"]
    lines += [
        f"{log.path}: {log.recovery_note}; {log.decisions} decisions, {log.samples:,} "
        f"samples; ended {log.ending}"
        for log in s.logs
    ]
    lines += [f"warning: {w}" for w in s.warnings if "named by 'resumes'" in w or "DAMAGED" in w]
    if s.plan_note:
        lines.append(f"plan not rebuilt: {s.plan_note}")
    return lines


def counts_table(s: Summary) -> TextTable:
    c = s.counts
    rows = [
        ("points planned", "-" if c.points_planned is None else str(c.points_planned)),
        ("accepted", str(c.accepted)),
        ("skipped", str(c.skipped)),
        ("not done", "-" if c.not_done is None else str(c.not_done)),
        ("repeated attempts (the operator's)", str(c.repeated)),
        ("retried attempts (after a fault, Ctrl-C or refusal)", str(c.retried)),
        ("aborted", str(c.aborted)),
        ("accepted outside tolerance", str(len(s.out_of_tolerance))),
        ("decisions in the logs", str(c.decisions)),
    ]
    if s.acquisitions:
        rows.append(("failed acquisitions", str(len(s.failed_acquisitions))))
    if c.accepted_conditions_out is not None:
        rows.append(("accepted at conditions out of tolerance", str(c.accepted_conditions_out)))
    if c.accepted_unmeasured:
        rows.append(("accepted without a measured pose", str(c.accepted_unmeasured)))
    return TextTable("Points", ("", "count"), rows)


def errors_table(s: Summary) -> TextTable:
    rows = [
        (
            _LABELS[e.quantity],
            str(e.n),
            num(e.max_abs),
            num(e.mean),
            num(e.rms),
            f"{e.worst_run} #{e.worst_index}" if e.n else "-",
        )
        for e in s.errors
    ]
    return TextTable(
        "Error (measured - commanded) over the final measurement of each accepted point",
        ("quantity", "n", "max |e|", "mean", "RMS", "worst point"),
        rows,
    )


def _said(verdict: bool | str | None) -> str:
    """The runner's logged verdict in a table cell."""
    if verdict is None:
        return "-"
    return verdict if isinstance(verdict, str) else ("in" if verdict else "out")


def tolerance_table(s: Summary) -> TextTable:
    rows = [
        (
            o.run,
            str(o.index),
            num(o.error_position_mm),
            num(o.tolerance_position_mm),
            num(o.error_alpha_deg),
            num(o.tolerance_alpha_deg),
            _said(o.logged_in_tolerance),
        )
        for o in s.out_of_tolerance
    ]
    return TextTable(
        f"Accepted points outside tolerance: {len(rows)}",
        (
            "run",
            "index",
            "position err [mm]",
            "tol [mm]",
            "alpha err [deg]",
            "tol [deg]",
            "runner said",
        ),
        rows,
        f"tolerance from {s.tolerance_source}",
    )


def repeatability_table(s: Summary) -> TextTable:
    rows = [
        (
            r.kind,
            r.run,
            str(r.point),
            str(r.n),
            num(r.std_x_mm),
            num(r.std_y_mm),
            num(r.std_alpha_deg),
            num(r.max_position_deviation_mm),
        )
        for r in s.repeatability
    ]
    return TextTable(
        f"Repeatability: {len(rows)} points measured more than once",
        (
            "kind",
            "run",
            "point / index",
            "n",
            "std x [mm]",
            "std y [mm]",
            "std alpha [deg]",
            "max dev. [mm]",
        ),
        rows,
        "passes: the same run and point across repeat passes; attempts: the measured attempts "
        "of one index. std: sample standard deviation (n - 1); max dev.: largest distance of a "
        "measured position from the group's mean position",
    )


def _seconds(value_s: float) -> str:
    """`42.5 s`, or `1 min 07 s` from a minute on (to the second: the difference column
    keeps the tenths)."""
    return duration(value_s) if abs(value_s) >= 60 else f"{value_s:.1f} s"


def _time_row(what: str, actual_s: float, planned_s: float | None) -> tuple[str, ...]:
    """One row of the times table: actual, planned and their difference."""
    if planned_s is None:
        return (what, _seconds(actual_s), "-", "-")
    difference_s = round(actual_s - planned_s, 1) + 0.0  # + 0.0: never "-0.0 s"
    return (what, _seconds(actual_s), _seconds(planned_s), f"{difference_s:+.1f} s")


def timing_table(s: Summary) -> TextTable:
    t = s.timing
    rows = [
        _time_row("move, all attempts", t.actual_move_s, t.planned_move_s),
        _time_row("settle, all attempts", t.actual_settle_s, t.planned_settle_s),
    ]
    note = t.note
    if t.mean_move_excess_s is not None:
        note += (
            f"; per point, actual - planned move: mean {t.mean_move_excess_s:+.2f} s, "
            f"max {t.max_move_excess_s:+.2f} s ({t.worst_run} #{t.worst_index})"
        )
    m = t.motion
    if m is not None:
        rows.append(
            _time_row(
                f"rig motion, all {m.legs} legs ({m.clock} clock)", m.rig_move_s, m.planned_move_s
            )
        )
        if m.host_overhead_s is not None:
            rows.append(_time_row("host overhead at the points", m.host_overhead_s, None))
        note += (
            "; rig motion: every leg commanded (park and approach legs, interrupted and "
            "repeated attempts included) against the plan's whole route; host overhead: "
            "the host's time at the points, operator waits excluded, beyond the rig's time"
        )
        note += "".join(f"; {w}" for w in m.warnings)
    return TextTable(
        f"Times of the {t.points} accepted points",
        ("", "actual", "planned", "actual - planned"),
        rows,
        note,
    )


def acquisitions_table(s: Summary) -> TextTable:
    rows = [
        (
            str(f.session),
            f.run,
            str(f.index),
            str(f.attempt),
            str(f.acquisition),
            "yes" if f.resumed else "",
            f.problem,
        )
        for f in s.failed_acquisitions
    ]
    return TextTable(
        f"Failed acquisitions: {len(rows)} of {s.acquisitions}",
        ("log", "run", "index", "attempt", "acquisition", "after a resume", "problem"),
        rows,
        "every acquisition of the tunnel's DAQ that failed, timed out, was malformed or "
        "interrupted (/cts/acquisition); the values of the last one of each attempt are in "
        "the points table as value_<name>",
    )


def uncertainty_table(s: Summary) -> TextTable | None:
    u = s.uncertainty
    if u is None:
        return None
    rows = [
        ("position [mm]", num(u.position_rms_mm), num(u.position_max_mm)),
        ("alpha [deg]", num(u.alpha_rms_deg, 6), num(u.alpha_max_deg, 6)),
    ]
    verdicts = (
        f"verdicts: {u.verdict_in} in, {u.verdict_out} out, {u.verdict_undecided} undecided "
        "(in: error + 2u within the tolerance; out: error - 2u beyond it; else undecided)"
    )
    if u.uncorrected:
        verdicts += f"; {u.uncorrected} read outside a linearity table (its INL uncorrected)"
    if u.assumed:
        verdicts += f"; the rig file's calibration is ASSUMED for: {u.assumed} (not in u)"
    return TextTable(
        f"Stated standard uncertainty u of the {u.n} final measurements",
        ("quantity", "RMS", "max"),
        rows,
        verdicts,
    )


def truth_table(s: Summary) -> TextTable | None:
    t = s.truth
    if t is None:
        return None
    rows = [
        (
            "truth error: true - commanded",
            num(t.truth_position_rms_mm),
            num(t.truth_position_max_mm),
            num(t.truth_alpha_rms_deg, 6),
            num(t.truth_alpha_max_deg, 6),
        ),
        (
            "measurement error: measured - true",
            num(t.measurement_position_rms_mm),
            num(t.measurement_position_max_mm),
            num(t.measurement_alpha_rms_deg, 6),
            num(t.measurement_alpha_max_deg, 6),
        ),
    ]
    agree = (
        f"verdicts agreeing with the truth's: {t.verdicts_agreeing} of {t.verdicts_compared}"
        " (undecided counts as a disagreement)"
        if t.verdicts_compared
        else "verdicts not compared: no tolerance (the plan was not rebuilt)"
    )
    return TextTable(
        f"SIMULATION: the {t.n} final measurements against the simulator's truth (/sim/true_pose)",
        ("", "position RMS [mm]", "max [mm]", "alpha RMS [deg]", "max [deg]"),
        rows,
        agree,
    )


def all_tables(s: Summary) -> list[TextTable]:
    tables = [
        counts_table(s),
        errors_table(s),
        tolerance_table(s),
        repeatability_table(s),
        timing_table(s),
    ]
    tables += [t for t in (uncertainty_table(s), truth_table(s)) if t is not None]
    if s.acquisitions:
        tables.append(acquisitions_table(s))
    if s.trajectories:
        tables.append(trajectories_table(s))
    return tables


def trajectories_table(s: Summary) -> TextTable:
    rows, notes = [], []
    for t in s.trajectories:
        last, p = t["last"] or {}, t["prediction"]
        name = f"{t['run']}/{t['index']}"
        rows.append(
            (
                name,
                str(t["steps"]),
                str(t["rig_poses"]),
                num(last.get("t_s"), 4),
                num(last.get("x_m"), 3),
                num(last.get("z_m"), 3),
                num(last.get("theta_deg"), 2),
                num(t["max_position_error_mm"], 4),
                num(t.get("max_position_uncertainty_mm"), 4),
            )
        )
        notes.append(f"{name} ended: {t['ended'] or 'not ended (interrupted)'}")
        if t.get("poses_not_in_tolerance"):
            notes.append(
                f"{name}: {t['poses_not_in_tolerance']} rig poses not in tolerance beyond "
                "doubt (out, or undecided)"
            )
        if p is not None:
            notes.append(
                f"{name} against its prediction, {p['compared_steps']} steps to t = "
                f"{num(p['until_t_s'], 4)} s: max |dx| {_g(p['max_difference_x_m'])} m, "
                f"|dz| {_g(p['max_difference_z_m'])} m, "
                f"|dtheta| {_g(p['max_difference_theta_deg'])} deg"
            )
    return TextTable(
        "Captive trajectories",
        (
            "run/point",
            "steps",
            "rig poses",
            "t s",
            "x m",
            "z m",
            "θ deg",
            "max error mm",
            "max u mm",
        ),
        rows,
        "; ".join(notes) + ". The last step's full-scale state (x downstream, z up, pitch "
        "nose-up: docs/trajectory.md); the error is the largest measured - commanded position "
        "over the rig poses, u the largest standard uncertainty stated of a measured position "
        '(as every point\'s: docs/runner.md, "The verdict"); trajectory.csv and '
        "trajectory-steps.csv hold every step.",
    )


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"

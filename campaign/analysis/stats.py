"""The numbers of `cts analyze`: counts, errors, tolerance, repeatability, times.

Definitions (docs/analysis.md):
- A point is (run, index). Its *final measurement* is its last `accepted`
  decision (log order, across every log of the campaign) whose `measured` is
  not null. Error statistics are over the final measurements only: one value
  per accepted point, whatever the attempts before it.
- error = measured - commanded, as logged; position error = hypot(error_x, error_y).
- max = max |e|, mean = sum(e) / n, RMS = sqrt(sum(e^2) / n).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from campaign.analysis.acquisition import FailedAcquisition, failed_acquisitions
from campaign.analysis.load import CampaignData, LogInfo
from campaign.analysis.trajectory import trajectory_summary
from campaign.analysis.truth import TruthStats, UncertaintyStats, truth_stats, uncertainty_stats
from cts_core.kinematics import MOVER_FIELDS_MM

ERROR_QUANTITIES = (*MOVER_FIELDS_MM, "x_mm", "y_mm", "alpha_deg", "position_mm")
MEASURED = ("x_mm", "y_mm", "alpha_deg", *MOVER_FIELDS_MM)


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of one error quantity over the final measurements."""

    quantity: str  # e.g. "dx_mm": the unit is in the name
    n: int
    max_abs: float
    mean: float
    rms: float
    worst_run: str
    worst_index: int


@dataclass(frozen=True)
class Counts:
    decisions: int
    points_planned: int | None  # from the log's metadata; None when unknown
    accepted: int  # points whose final decision is accepted
    skipped: int  # points whose final decision is skipped
    not_done: int | None  # planned points with no accepted or skipped decision
    repeated: int  # `repeated` decisions the operator chose (each an attempt done again)
    aborted: int  # `aborted` decisions
    accepted_unmeasured: int  # accepted with no measured pose (no forward solution)
    retried: int = 0  # `repeated` decisions after a fault, a Ctrl-C or a refusal (a retry)
    # Accepted decisions whose attempt read the tunnel's conditions out of tolerance
    # (the operator accepted them); None when no point read the conditions.
    accepted_conditions_out: int | None = None


@dataclass(frozen=True)
class OutOfTolerance:
    run: str
    index: int
    error_position_mm: float
    error_alpha_deg: float
    tolerance_position_mm: float | None
    tolerance_alpha_deg: float | None
    logged_in_tolerance: bool | str | None  # True, False, "undecided" or None


@dataclass(frozen=True)
class Spread:
    """Repeatability of one point measured more than once."""

    kind: str  # "passes": same run and point across repeat passes; "attempts": same (run, index)
    run: str
    point: int  # the point within a pass ("passes") or the index ("attempts")
    n: int
    std_x_mm: float  # sample standard deviation (ddof = 1) of the measured pose
    std_y_mm: float
    std_alpha_deg: float
    range_x_mm: float  # max - min
    range_y_mm: float
    range_alpha_deg: float
    max_position_deviation_mm: float  # largest hypot distance from the group's mean (x, y)


@dataclass(frozen=True)
class Timing:
    """Actual move and settle times of the accepted points against the plan's estimate."""

    points: int
    actual_move_s: float  # every attempt's move time, summed
    planned_move_s: float | None
    actual_settle_s: float
    planned_settle_s: float | None
    mean_move_excess_s: float | None  # mean over points of (actual - planned) move time
    max_move_excess_s: float | None
    worst_run: str
    worst_index: int
    note: str
    motion: Motion | None = None


@dataclass(frozen=True)
class Motion:
    """Every leg the rig moved (/cts/command), on the rig's clock and the host's.

    `rig_move_s` is the legs' motion time on the driver's clock (`clock`: "rig"
    when the driver reports the rig's own clock, "host" otherwise); `planned_move_s`
    the plan's whole route from park and back. `host_overhead_s` is the host's time
    at the points (moves and settling, operator waits excluded) beyond what the
    rig's time takes at the clock's scale. `warnings` say when the clocks cannot be
    taken at their word.
    """

    legs: int
    rig_move_s: float
    planned_move_s: float | None
    host_wall_s: float
    host_overhead_s: float | None
    clock: str
    rig_per_wall: float | None
    warnings: tuple[str, ...]


@dataclass
class Summary:
    campaign: str
    logs: list[LogInfo]
    missing_logs: list[str]
    plan_note: str
    counts: Counts
    errors: list[ErrorStats]
    out_of_tolerance: list[OutOfTolerance]
    tolerance_source: str
    repeatability: list[Spread]
    timing: Timing
    warnings: list[str] = field(default_factory=list)
    acquisitions: int = 0  # finished acquisitions of the tunnel's DAQ, failed ones included
    failed_acquisitions: list[FailedAcquisition] = field(default_factory=list)
    uncertainty: UncertaintyStats | None = None  # the measurements' stated uncertainty
    truth: TruthStats | None = None  # against the simulator's truth (--sim-truth logs only)
    # One summary per captive trajectory (campaign.analysis.trajectory.trajectory_summary).
    trajectories: list[dict[str, Any]] = field(default_factory=list)

    def error(self, quantity: str) -> ErrorStats:
        return next(e for e in self.errors if e.quantity == quantity)

    def as_json(self) -> dict[str, Any]:
        """Plain JSON values; NaN and infinities become null."""
        doc = asdict(self)
        for log in doc["logs"]:
            log["path"] = str(log["path"])
        plain: dict[str, Any] = _finite(doc)
        return plain


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.generic):
        return _finite(value.item())
    return value


def final_mask(points: pd.DataFrame) -> pd.Series:
    """True on each point's final measurement: its last accepted decision with a measured pose."""
    accepted = (points["decision"] == "accepted") & points["measured_x_mm"].notna()
    last = points[accepted].groupby(["run", "index"], sort=False).tail(1).index
    return pd.Series(points.index.isin(last), index=points.index)


def error_stats(quantity: str, values: np.ndarray, runs: list[str], idx: list[int]) -> ErrorStats:
    """max |e|, mean and RMS of one error column (NaN for no values)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return ErrorStats(quantity, 0, math.nan, math.nan, math.nan, "", 0)
    worst = int(np.argmax(np.abs(v)))
    return ErrorStats(
        quantity=quantity,
        n=int(v.size),
        max_abs=float(np.max(np.abs(v))),
        mean=float(np.mean(v)),
        rms=float(np.sqrt(np.mean(v * v))),
        worst_run=str(runs[worst]),
        worst_index=int(idx[worst]),
    )


def _final_decisions(points: pd.DataFrame) -> pd.Series:
    """Per (run, index): accepted or skipped if any such decision, else the last decision."""
    order = points["decision"].map({"accepted": 2, "skipped": 1}).fillna(0)
    ranked = points.assign(_rank=order, _pos=np.arange(len(points)))
    best = ranked.sort_values(["_rank", "_pos"]).groupby(["run", "index"], sort=False).tail(1)
    return best.set_index(["run", "index"])["decision"]


def counts_of(data: CampaignData) -> Counts:
    p = data.points
    final = _final_decisions(p) if len(p) else pd.Series(dtype=object)
    planned_text = data.metadata.get("points", "")
    planned = int(planned_text) if planned_text.isdigit() else None
    accepted = int((final == "accepted").sum())
    skipped = int((final == "skipped").sum())
    unmeasured = (p["decision"] == "accepted") & p["measured_x_mm"].isna()
    retried = retries(p)
    conditions_out = None
    if "conditions_in_tolerance" in p.columns:
        out = p["conditions_in_tolerance"].astype(object) == False  # noqa: E712 (None stays out)
        conditions_out = int(((p["decision"] == "accepted") & out).sum())
    return Counts(
        decisions=len(p),
        points_planned=planned,
        accepted=accepted,
        skipped=skipped,
        not_done=None if planned is None else planned - accepted - skipped,
        repeated=int(((p["decision"] == "repeated") & ~retried).sum()),
        aborted=int((p["decision"] == "aborted").sum()),
        accepted_unmeasured=int(unmeasured.sum()),
        retried=int(retried.sum()),
        accepted_conditions_out=conditions_out,
    )


def retries(points: pd.DataFrame) -> pd.Series:
    """The rows that are retries: `repeated` decisions the runner made after a problem
    (their `retry`; before the field, the reason the runner gave them)."""
    if not len(points):
        return pd.Series(dtype=bool)
    flagged = points["retry"].astype(object) == True if "retry" in points else False  # noqa: E712
    said = points["reason"].fillna("").str.startswith("retried after:")
    return (points["decision"] == "repeated") & (flagged | said)


def errors_of(final: pd.DataFrame) -> list[ErrorStats]:
    runs, idx = final["run"].tolist(), final["index"].tolist()
    return [error_stats(q, final[f"error_{q}"].to_numpy(), runs, idx) for q in ERROR_QUANTITIES]


def out_of_tolerance(final: pd.DataFrame) -> tuple[list[OutOfTolerance], str]:
    """Final measurements outside their point's tolerance, the runner's own test:
    position error > tolerance_position_mm or |alpha error| > tolerance_alpha_deg.
    Without the plan, the logged in_tolerance verdict is used."""
    if "tolerance_position_mm" in final and final["tolerance_position_mm"].notna().all():
        outside = (final["error_position_mm"] > final["tolerance_position_mm"]) | (
            final["error_alpha_deg"].abs() > final["tolerance_alpha_deg"]
        )
        source = "the run matrix attached to the log"
    else:
        outside = final["in_tolerance"].astype(object) == False  # noqa: E712 (None stays out)
        source = "the runner's logged in_tolerance verdict (the plan was not rebuilt)"
    rows = final[outside.to_numpy(dtype=bool)]
    has_tol = "tolerance_position_mm" in rows
    return [
        OutOfTolerance(
            run=str(r["run"]),
            index=int(r["index"]),
            error_position_mm=float(r["error_position_mm"]),
            error_alpha_deg=float(r["error_alpha_deg"]),
            tolerance_position_mm=float(r["tolerance_position_mm"]) if has_tol else None,
            tolerance_alpha_deg=float(r["tolerance_alpha_deg"]) if has_tol else None,
            logged_in_tolerance=_logged(r["in_tolerance"]),
        )
        for _, r in rows.iterrows()
    ], source


def _logged(value: object) -> bool | str | None:
    """The runner's verdict as logged: true, false, "undecided", or None."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return value if value == "undecided" else bool(value)


def spread_of(kind: str, run: str, point: int, group: pd.DataFrame) -> Spread:
    m = {k: group[f"measured_{k}"].to_numpy(dtype=float) for k in MEASURED}
    deviation = np.hypot(m["x_mm"] - m["x_mm"].mean(), m["y_mm"] - m["y_mm"].mean())
    return Spread(
        kind=kind,
        run=run,
        point=point,
        n=len(group),
        std_x_mm=float(np.std(m["x_mm"], ddof=1)),
        std_y_mm=float(np.std(m["y_mm"], ddof=1)),
        std_alpha_deg=float(np.std(m["alpha_deg"], ddof=1)),
        range_x_mm=float(np.ptp(m["x_mm"])),
        range_y_mm=float(np.ptp(m["y_mm"])),
        range_alpha_deg=float(np.ptp(m["alpha_deg"])),
        max_position_deviation_mm=float(deviation.max()),
    )


def repeatability(points: pd.DataFrame, final: pd.DataFrame) -> list[Spread]:
    """Points measured more than once: across repeat passes (the final measurement of each
    index with the same run and point), and across the measured attempts of one index."""
    spreads = []
    for (run, _), group in final.groupby(["run", "point"], sort=False):
        if group["index"].nunique() >= 2:
            spreads.append(spread_of("passes", str(run), int(group["point"].iloc[0]), group))
    measured = points[points["measured_x_mm"].notna()]
    for (run, _), group in measured.groupby(["run", "index"], sort=False):
        if len(group) >= 2:
            spreads.append(spread_of("attempts", str(run), int(group["index"].iloc[0]), group))
    return spreads


def timing(points: pd.DataFrame, final: pd.DataFrame, plan_note: str) -> Timing:
    """Per accepted point: every attempt's move_s (and settle_s) summed, against the plan."""
    keys = final[["run", "index"]]
    attempts = points.merge(keys, on=["run", "index"])
    per_point = attempts.groupby(["run", "index"], sort=False)[["move_s", "settle_s"]].sum()
    actual_move = float(per_point["move_s"].sum())
    actual_settle = float(per_point["settle_s"].sum())
    if "planned_move_s" not in final or final["planned_move_s"].isna().any() or not len(final):
        note = plan_note or "no accepted point"
        return Timing(len(final), actual_move, None, actual_settle, None, None, None, "", 0, note)
    planned = final.set_index(["run", "index"])[["planned_move_s", "planned_settle_s"]]
    excess = per_point["move_s"] - planned["planned_move_s"].reindex(per_point.index)
    worst_run, worst_index = excess.index[int(np.argmax(excess.to_numpy()))]
    return Timing(
        points=len(final),
        actual_move_s=actual_move,
        planned_move_s=float(planned["planned_move_s"].sum()),
        actual_settle_s=actual_settle,
        planned_settle_s=float(planned["planned_settle_s"].sum()),
        mean_move_excess_s=float(excess.mean()),
        max_move_excess_s=float(excess.max()),
        worst_run=str(worst_run),
        worst_index=int(worst_index),
        note="actual: every attempt at the point (approach legs included); "
        "planned: the plan's legs into the point from the previous one",
    )


def motion(data: CampaignData, plan_total_move_s: float | None) -> Motion | None:
    """Planned against rig motion time, and the host's overhead, from every leg's record."""
    commands = data.commands
    if not len(commands) or "move_s" not in commands or commands["move_s"].isna().all():
        return None  # a log from before the route was recorded leg by leg
    rig_move = float(commands["move_s"].sum())
    clock = data.metadata.get("clock", "")
    scale_text = data.metadata.get("rig_per_wall", "")
    scale = float(scale_text) if scale_text else None
    points = data.points
    wall = float(points["wall_s"].sum()) if "wall_s" in points else 0.0
    overhead = None
    if scale is not None and math.isfinite(scale) and "wall_s" in points:
        rig_time = float(points["move_s"].sum() + points["settle_s"].sum())
        overhead = wall - rig_time / scale
    warnings = []
    if scale is not None and scale != 1.0:
        speed = "without waiting" if math.isinf(scale) else f"{scale:g} times as fast as the host's"
        warnings.append(f"the rig's clock was scaled: it ran {speed} (a simulator)")
    planned = plan_total_move_s
    if planned and clock == "host" and rig_move < 0.5 * planned:
        warnings.append(
            f"the rig moved in {rig_move / planned:.2f} of the planned time on the host's clock: "
            "its clock is scaled (a firmware simulator) or its speed limits are not the rig file's"
        )
    return Motion(
        len(commands), rig_move, planned, wall, overhead, clock or "unknown", scale, tuple(warnings)
    )


def _warnings(data: CampaignData) -> list[str]:
    notes = [
        f"{log.path}: {log.recovery_note}" for log in data.logs if not log.complete or log.lost
    ]
    notes += [f"{log.path}: DAMAGED {what}" for log in data.logs for what in log.damaged]
    points = data.points
    if len(points):
        accepted = points[points["decision"] == "accepted"]
        keys = list(zip(accepted["run"], accepted["index"], strict=True))
        for (run, index), n in collections.Counter(keys).items():
            if n < 2:
                continue
            notes.append(
                f"run {run} point {index} was accepted {n} times (the last measurement "
                "counts): the operator went to it again, or the campaign was resumed twice "
                "from one log"
            )
    notes += [f"earlier log named by 'resumes' but not given: {m}" for m in data.missing]
    resumed = collections.Counter(
        (log.path.resolve().parent / log.resumes).resolve() for log in data.logs if log.resumes
    )
    notes += [
        f"{n} of these logs resume {earlier}: the campaign was resumed twice from one log "
        "(its points after it may be done twice)"
        for earlier, n in resumed.items()
        if n > 1
    ]
    return notes


def _with_motion(t: Timing, data: CampaignData) -> Timing:
    plan = data.context.plan
    m = motion(data, None if plan is None else plan.total_move_s)
    return dataclasses.replace(t, motion=m)


def summarize(data: CampaignData) -> Summary:
    """Every number of the summary, from the DataFrames of `load`."""
    points = data.points
    final = points[final_mask(points)] if len(points) else points
    oot, source = out_of_tolerance(final)
    times = _with_motion(timing(points, final, data.context.note), data)
    clock_warnings = list(times.motion.warnings) if times.motion else []
    return Summary(
        campaign=data.campaign,
        logs=data.logs,
        missing_logs=data.missing,
        plan_note=data.context.note,
        counts=counts_of(data),
        errors=errors_of(final),
        out_of_tolerance=oot,
        tolerance_source=source,
        repeatability=repeatability(points, final),
        timing=times,
        warnings=_warnings(data) + clock_warnings,
        acquisitions=len(data.acquisitions),
        failed_acquisitions=failed_acquisitions(data.acquisitions),
        uncertainty=uncertainty_stats(final, data.metadata.get("calibration_assumed", "")),
        truth=truth_stats(final),
        trajectories=[trajectory_summary(f) for f in data.trajectories],
    )

"""A plan as people (rich table) and tools (CSV, JSON) read it."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

from rich.table import Table

from campaign.output import duration
from campaign.planning.plan import Plan, PlannedPoint
from campaign.planning.route import Leg
from cts_core.kinematics import AXIS_NAMES, MOVER_FIELDS_MM
from cts_core.rig import TunnelTimes
from schemas.expand import MatrixPoint

CSV_COLUMNS = (
    "run",
    "index",
    "repeat",
    "mach",
    "pressure_bar",
    "theta_deg",
    "x_mm",
    "y_mm",
    "alpha_deg",
    *MOVER_FIELDS_MM,
    *(f"{name}_steps" for name in AXIS_NAMES),
    "move_s",
    "settle_s",
    "min_clearance_mm",
    "nearest",
    "status",
    "reason",
    "source",
)


def plan_csv(plan: Plan) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for point in plan.points:
        writer.writerow(point.as_json())
    return out.getvalue()


_COLUMNS = ("#", "x mm", "y mm", "α deg", "dx mm", "dyf mm", "dym mm", "legs", "move s")


@dataclass(frozen=True)
class RunTable:
    """One run of the plan as a table, with the notes that follow it (refusals, approaches
    from the other side), one line each."""

    table: Table
    notes: tuple[str, ...]


def plan_tables(plan: Plan) -> list[RunTable]:
    """One table per run (its tunnel condition in the title), points in visiting order; a
    sting change (the theta-change leg to park) is a row of its own where it comes, and
    the last table ends with the move to park."""
    tables: list[tuple[Table, list[str]]] = []
    current: str | None = None
    legs = _LegsInOrder(plan)
    previous: PlannedPoint | None = None  # the last point visited
    for p in plan.points:
        m = p.point
        if m.run != current:
            current = m.run
            count = sum(1 for q in plan.points if q.point.run == m.run)
            tables.append((_run_table(m, count), []))
        table, notes = tables[-1]
        if p.ok and previous is not None and m.theta_deg != previous.point.theta_deg:
            before = p.legs[0].seq if p.legs else len(plan.route.legs)
            _park_row(table, notes, legs.until(before), plan, m.theta_deg)
        table.add_row(*_point_cells(p))
        where = f"{m.run} point {m.index}"
        if not p.ok:
            notes.append(f"{where} refused: {p.reason}")
        elif p.approach_note:
            notes.append(f"{where}: {p.approach_note}")
        if p.ok and m.trajectory is not None:
            notes.append(f"{where}: the trajectory starts here (its carriage pose)")
        if p.ok and any(leg.purpose == "detour" for leg in p.legs):
            through = "; ".join(
                f"x {w.x_mm:g} mm, y {w.y_mm:g} mm, alpha {w.alpha_deg:g} deg" for w in m.waypoints
            )
            notes.append(f"{where}: reached through its waypoint(s) {through} (detour legs)")
        previous = p if p.ok else previous
    if tables:
        _park_row(*tables[-1], legs.until(len(plan.route.legs)), plan, None)
    return [RunTable(table, tuple(notes)) for table, notes in tables]


def _run_table(m: MatrixPoint, count: int) -> Table:
    table = Table(
        title=f"Run {m.run}: Mach {m.mach:g}, {m.pressure_bar:g} bar, "
        f"theta {m.theta_deg:g} deg, {count} points",
        header_style="bold",
    )
    for name in (*_COLUMNS, "clear mm"):
        table.add_column(name, justify="right")
    table.add_column("status")
    return table


def _point_cells(p: PlannedPoint) -> list[str]:
    m = p.point
    movers = [f"{v:.3f}" if math.isfinite(v) else "-" for v in p.movers_mm]
    status = "ok" if p.ok else "[red]refused[/red]"
    return [
        str(m.index),
        f"{m.x_mm:g}",
        f"{m.y_mm:g}",
        f"{m.alpha_deg:g}",
        *movers,
        str(len(p.legs)),
        f"{p.move_s:.1f}",
        _clearance(p.min_clearance_mm),
        status,
    ]


def _clearance(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.1f}"


class _LegsInOrder:
    """The route's legs to park (theta-change, park), handed out once each in route order."""

    def __init__(self, plan: Plan) -> None:
        self._legs = list(plan.park_legs)

    def until(self, seq: int) -> list[Leg]:
        taken = [leg for leg in self._legs if leg.seq < seq]
        self._legs = [leg for leg in self._legs if leg.seq >= seq]
        return taken


def _park_row(
    table: Table, notes: list[str], legs: list[Leg], plan: Plan, theta_deg: float | None
) -> None:
    """A row for the move to park (none to make: the movers are there already): before a
    sting change to `theta_deg`, with a note of the tunnel's time for it, or at the end
    (None)."""
    if not legs and theta_deg is None:
        return
    move_s = sum(leg.move_s for leg in legs)
    clearance = min((leg.min_clearance_mm for leg in legs), default=float("nan"))
    if theta_deg is None:
        label, status = "park", "end"
    else:
        label, status = "θ", f"theta {theta_deg:g}"
        note = f"θ: to park, where the sting tip is changed to theta {theta_deg:g} deg"
        seconds = plan.tunnel_times.theta_change_s
        notes.append(note + (f" (about {duration(seconds)})" if seconds else ""))
    table.add_row(
        label,
        "",
        "",
        "",
        *(f"{v:.3f}" for v in plan.park_mm),
        str(len(legs)),
        f"{move_s:.1f}",
        _clearance(clearance),
        status,
    )


def plan_summary(plan: Plan) -> list[str]:
    ok = len(plan.points) - plan.refused
    lines = [
        f"{len(plan.points)} points: {ok} ok, {plan.refused} refused",
        f"moving {duration(plan.total_move_s)} (including {duration(plan.park_move_s)} to the "
        f"park position), total with settling {duration(plan.total_s)}",
    ]
    lines.append(estimate_line(plan))
    clear = [p.min_clearance_mm for p in plan.points if p.ok]
    if clear:
        lines.append(
            f"least clearance along the moves: {min(clear):.1f} mm "
            f"(park moves {plan.park_min_clearance_mm:.1f} mm)"
        )
    lines += [f"refused: {problem}" for problem in plan.park_problems]
    for p in plan.trajectories:
        trajectory = p.point.trajectory
        if trajectory is not None:
            lines.append(
                f"run {p.point.run} point {p.point.index}: {trajectory.describe()} (the "
                f"estimate counts the settle and the acquisition of its {trajectory.evaluations} "
                "rig poses at most; not their moves, unknown until flown)"
            )
    if plan.order == "shortest":
        saved = plan.written_order_move_s - plan.total_move_s
        lines.append(
            f"shortest order saves {duration(saved)} of moving against the written order "
            f"({duration(plan.written_order_move_s)})"
        )
    return lines


def estimate_line(plan: Plan) -> str:
    """The entry's time with the tunnel's, and where it goes; says so when the rig file
    and the matrix give no tunnel times (the estimate is then the positioning only)."""
    estimate = plan.estimate
    line = f"estimate with the tunnel: about {duration(estimate.total_s)}: {estimate.parts()}"
    if plan.tunnel_times == TunnelTimes():
        line += (
            " (no tunnel times given: `tunnel.times` in the rig file or `tunnel_times` "
            "in the matrix)"
        )
    return line

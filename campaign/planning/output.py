"""A plan as people (rich table) and tools (CSV, JSON) read it."""

from __future__ import annotations

import csv
import io
import math

from rich.markup import escape
from rich.table import Table

from campaign.output import duration
from campaign.planning.plan import Plan
from cts_core.kinematics import AXIS_NAMES, MOVER_FIELDS_MM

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


def plan_tables(plan: Plan) -> list[Table]:
    """One table per run (its tunnel condition in the title), points in visiting order."""
    tables: list[Table] = []
    current: str | None = None
    for p in plan.points:
        m = p.point
        if m.run != current:
            current = m.run
            count = sum(1 for q in plan.points if q.point.run == m.run)
            table = Table(
                title=f"Run {m.run}: Mach {m.mach:g}, {m.pressure_bar:g} bar, "
                f"theta {m.theta_deg:g} deg, {count} points",
                title_justify="left",
                header_style="bold",
            )
            for name in (
                "#",
                "x mm",
                "y mm",
                "α deg",
                "dx mm",
                "dyf mm",
                "dym mm",
                "legs",
                "move s",
                "clear mm",
            ):
                table.add_column(name, justify="right", no_wrap=True)
            table.add_column("status", ratio=1)
            tables.append(table)
        movers = [f"{v:.3f}" for v in p.movers_mm] if p.ok else ["-", "-", "-"]
        status = "ok" if p.ok else f"[red]refused[/red]: {escape(p.reason)}"
        if p.ok and m.trajectory is not None:
            status = "ok: the trajectory starts here"
        clearance = "-" if math.isnan(p.min_clearance_mm) else f"{p.min_clearance_mm:.1f}"
        tables[-1].add_row(
            str(m.index),
            f"{m.x_mm:g}",
            f"{m.y_mm:g}",
            f"{m.alpha_deg:g}",
            *movers,
            str(len(p.legs)),
            f"{p.move_s:.1f}",
            clearance,
            status,
        )
    return tables


def plan_summary(plan: Plan) -> list[str]:
    ok = len(plan.points) - plan.refused
    lines = [
        f"{len(plan.points)} points: {ok} ok, {plan.refused} refused",
        f"moving {duration(plan.total_move_s)} (including {duration(plan.park_move_s)} to the "
        f"park position), total with settling {duration(plan.total_s)}",
    ]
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
            bound = trajectory.evaluations * p.point.settle_s
            lines.append(
                f"run {p.point.run} point {p.point.index}: {trajectory.describe()} (not in the "
                f"time above: up to {duration(bound)} of settling, and each pose's move)"
            )
    if plan.order == "shortest":
        saved = plan.written_order_move_s - plan.total_move_s
        lines.append(
            f"shortest order saves {duration(saved)} of moving against the written order "
            f"({duration(plan.written_order_move_s)})"
        )
    return lines

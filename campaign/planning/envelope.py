"""A plan drawn over the collision envelope: one picture per sting tip angle."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from campaign.planning.envelope_plot import PlannedPoints, clearance_top_mm, plot_envelope
from campaign.planning.plan import Plan, PlannedPoint
from campaign.planning.route import Leg
from cts_core.rig import Rig
from cts_core.steps import step_rows_to_movers


def _groups_by_theta(plan: Plan) -> dict[float, list[list[PlannedPoint]]]:
    """Contiguous blocks of the visiting order with the same theta, grouped by theta."""
    groups: dict[float, list[list[PlannedPoint]]] = {}
    previous: float | None = None
    for p in plan.points:
        theta = p.point.theta_deg
        if theta != previous:
            groups.setdefault(theta, []).append([])
            previous = theta
        groups[theta][-1].append(p)
    return groups


def planned_points(
    rig: Rig, blocks: list[list[PlannedPoint]], theta_deg: float, legs: list[Leg] | None = None
) -> PlannedPoints:
    """The plot's view of a plan's points at one theta; each block starts at park.

    `legs`, the route's legs at this theta, are drawn as the paths the rig moves along.
    """
    points = [p for block in blocks for p in block]
    from_index = []
    offset = 0
    for block in blocks:
        last = -1  # park
        for k, p in enumerate(block):
            from_index.append(last)
            if p.ok:
                last = offset + k
        offset += len(block)
    return PlannedPoints(
        movers_mm=np.array([p.movers_mm for p in points], dtype=float),
        theta_deg=theta_deg,
        min_clearance_mm=np.array([p.min_clearance_mm for p in points], dtype=float),
        refused=np.array([not p.ok for p in points]),
        home_mm=np.array(rig.park_mm, dtype=float),
        labels=[f"{p.point.run} #{p.point.index}" for p in points],
        from_index=np.array(from_index),
        legs_mm=None if legs is None else _legs_mm(rig, legs),
        legs_clearance_mm=None
        if legs is None
        else np.array([leg.min_clearance_mm for leg in legs], dtype=float),
    )


def _legs_mm(rig: Rig, legs: list[Leg]) -> np.ndarray:
    steps = np.array([[leg.start_steps, leg.end_steps] for leg in legs], dtype=float)
    legs_mm = step_rows_to_movers(steps.reshape(-1, 2, 3), rig.steps_per_mm)
    return legs_mm


def envelope_paths(plan: Plan, out_png: Path) -> list[Path]:
    """The files `draw_plan` writes: OUT.png for the first theta of the plan,
    OUT-theta<deg>.png for each other one."""
    return [
        out_png if n == 0 else out_png.with_name(f"{out_png.stem}-theta{theta:g}{out_png.suffix}")
        for n, theta in enumerate(_groups_by_theta(plan))
    ]


def draw_plan(rig: Rig, plan: Plan, out_png: Path) -> list[Path]:
    """OUT.png for the first theta of the plan, OUT-theta<deg>.png for each other one."""
    written = []
    # One colour bar for every picture: a colour is the same clearance at every theta.
    top = clearance_top_mm(np.array([p.min_clearance_mm for p in plan.points if p.ok]))
    paths = envelope_paths(plan, out_png)
    for out, (theta, blocks) in zip(paths, _groups_by_theta(plan).items(), strict=True):
        refused = sum(1 for block in blocks for p in block if not p.ok)
        count = sum(len(block) for block in blocks)
        title = (
            f"Campaign {plan.campaign} on rig {rig.name}, theta {theta:g} deg: "
            f"{count} points, {refused} refused"
        )
        legs = [leg for leg in plan.route.legs if leg.theta_deg == theta]
        points = planned_points(rig, blocks, theta, legs)
        written.append(plot_envelope(rig, points, out, title, top))
    return written

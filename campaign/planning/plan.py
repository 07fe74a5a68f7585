"""The dry run of a matrix: every point through the inverse kinematics, the route of
every leg (campaign.planning.route) checked whole, whole steps, and the time each
leg takes. No hardware is touched.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from campaign.errors import InvalidInput
from campaign.planning.approach import Approach, direction_note, directions
from campaign.planning.estimate import Estimate, estimate_time
from campaign.planning.inputs import Inputs
from campaign.planning.ordering import shortest_sequence
from campaign.planning.poses import mover_fields
from campaign.planning.route import (
    MAX_DETOUR_SEARCHES,
    Leg,
    Route,
    Stops,
    park_steps,
    plan_route,
)
from cts_core.gate import MoveCheck, MoveGate, Steps3
from cts_core.kinematics import AXIS_NAMES, Movers, Movers3, inverse
from cts_core.limits import check_movers
from cts_core.rig import Rig, TunnelTimes
from cts_core.steps import to_steps
from schemas.expand import ExpandedMatrix, MatrixPoint
from schemas.matrix import POSE_AXES
from schemas.source import Problem

Order = Literal["as-written", "shortest"]


@dataclass(frozen=True)
class PlannedPoint:
    point: MatrixPoint
    movers_mm: Movers3  # the movers' targets (NaN where the pose has none)
    steps: Steps3  # the whole motor steps they are commanded
    status: Literal["ok", "refused"]
    reason: str
    legs: tuple[Leg, ...] = ()  # the route's legs into this point, in order (none if refused)
    refusal: MoveCheck | None = None  # the verdict on the unsafe leg, where the route refused it
    # The direction each mover finally moves in towards the point (approach.directions),
    # and the plan's words where one is not the written direction.
    approach: tuple[int, int, int] = (1, 1, 1)
    approach_note: str = ""
    # The movers' targets of the point's waypoints (schemas.expand.Waypoint), in order:
    # moved through (the `detour` legs) on the way to it, never measured.
    waypoints_mm: tuple[Movers3, ...] = ()

    @property
    def move_s(self) -> float:
        """The moves into this point from the previous point visited (0 if refused)."""
        return sum(leg.move_s for leg in self.legs)

    @property
    def min_clearance_mm(self) -> float:
        """Least clearance along the legs into this point (NaN: not checked)."""
        if self.refusal is not None:
            c = self.refusal.min_clearance_mm
            return float("nan") if c is None else c
        return min((leg.min_clearance_mm for leg in self.legs), default=float("nan"))

    @property
    def nearest(self) -> str:
        """The pair of parts nearest on those legs, e.g. "store nose / lower wall"."""
        if self.refusal is not None:
            return self.refusal.nearest
        checks = [leg.check for leg in self.legs if leg.check is not None]
        if not checks:
            return ""
        return min(checks, key=lambda c: c.min_clearance_mm or 0.0).nearest

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def _movers_json(self) -> dict[str, object]:
        """The movers' fields, null for a mover with no target (a pose with no solution)."""
        fields: dict[str, object] = dict(mover_fields(self.movers_mm, self.steps))
        for name, mm in zip(AXIS_NAMES, self.movers_mm, strict=True):
            if not math.isfinite(mm):
                fields[f"{name}_mm"] = fields[f"{name}_steps"] = None
        return fields

    def as_json(self) -> dict[str, object]:
        p = self.point
        return {
            "run": p.run,
            "index": p.index,
            "repeat": p.repeat,
            "mach": p.mach,
            "pressure_bar": p.pressure_bar,
            "theta_deg": p.theta_deg,
            "x_mm": p.x_mm,
            "y_mm": p.y_mm,
            "alpha_deg": p.alpha_deg,
            **self._movers_json(),
            "move_s": self.move_s,
            "settle_s": p.settle_s,
            "min_clearance_mm": _finite(self.min_clearance_mm),
            "nearest": self.nearest,
            "status": self.status,
            "reason": self.reason,
            "source": str(p.origin),
            "legs": [leg.as_json() for leg in self.legs],
            "approach": dict(zip(AXIS_NAMES, self.approach, strict=True)),
            "approach_note": self.approach_note,
        }


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


@dataclass(frozen=True)
class Plan:
    campaign: str
    rig: str
    order: Order
    points: tuple[PlannedPoint, ...]
    route: Route  # every leg from park and back, the approach legs included
    written_order_move_s: float  # total move time had the points been taken as written
    tunnel_times: TunnelTimes = field(default_factory=TunnelTimes)  # the matrix's, else the rig's
    park_mm: Movers3 = (0.0, 0.0, 0.0)  # the rig's park position, where theta is changed

    @property
    def park_legs(self) -> tuple[Leg, ...]:
        return self.route.park_legs

    @property
    def trajectories(self) -> tuple[PlannedPoint, ...]:
        """The points a captive trajectory is flown from (its carriage pose)."""
        return tuple(p for p in self.points if p.point.trajectory is not None)

    @property
    def park_move_s(self) -> float:
        """The moves to the park position: before each theta change, and at the end."""
        return sum(leg.move_s for leg in self.park_legs)

    @property
    def park_min_clearance_mm(self) -> float:
        return min((leg.min_clearance_mm for leg in self.park_legs), default=float("nan"))

    @property
    def park_problems(self) -> tuple[str, ...]:
        """Unsafe moves to park; empty when all are safe."""
        return self.route.problems

    @property
    def refused(self) -> int:
        return sum(1 for p in self.points if not p.ok)

    @property
    def safe(self) -> bool:
        """Every point reachable along checked legs, and every move to park too."""
        return self.refused == 0 and not self.park_problems

    @property
    def total_move_s(self) -> float:
        return self.route.total_move_s

    @property
    def total_s(self) -> float:
        """Positioning only: every move and every settle (`estimate` adds the tunnel)."""
        return self.estimate.positioning_s

    @property
    def estimate(self) -> Estimate:
        """The whole entry's time, the tunnel's changes and acquisitions included."""
        visited = [p.point for p in self.points if p.ok]
        return estimate_time(self.route.legs, visited, self.tunnel_times)

    def as_json(self) -> dict[str, object]:
        return {
            "campaign": self.campaign,
            "rig": self.rig,
            "order": self.order,
            "points": [p.as_json() for p in self.points],
            "legs": [leg.as_json() for leg in self.park_legs],
            "total_move_s": self.total_move_s,
            "total_s": self.total_s,
            "park_move_s": self.park_move_s,
            "park_min_clearance_mm": _finite(self.park_min_clearance_mm),
            "park_problems": list(self.park_problems),
            "written_order_move_s": self.written_order_move_s,
            "refused": self.refused,
            "estimate": self.estimate.as_json(),
            "tunnel_times": asdict(self.tunnel_times),
            "trajectories": [
                {"run": p.point.run, "index": p.point.index, **p.point.trajectory.as_json()}
                for p in self.trajectories
                if p.point.trajectory is not None
            ],
        }


def _solve(rig: Rig, points: list[MatrixPoint]) -> tuple[np.ndarray, list[str]]:
    """Mover targets (N, 3) and a refusal reason per point ('' when reachable)."""
    n = len(points)
    x = np.fromiter((p.x_mm for p in points), float, n)
    y = np.fromiter((p.y_mm for p in points), float, n)
    alpha = np.fromiter((p.alpha_deg for p in points), float, n)
    theta = np.fromiter((p.theta_deg for p in points), float, n)
    return _solve_poses(rig, x, y, alpha, theta)


def _solve_poses(
    rig: Rig, x: np.ndarray, y: np.ndarray, alpha: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, list[str]]:
    """Mover targets (N, 3) of poses, and why each cannot be reached ('' when it can)."""
    reasons = [""] * len(x)
    # |theta - alpha| >= 90 deg has no inverse; solve the others and refuse these.
    foldable = ~(np.abs(theta - alpha) < 90.0)
    for i in np.flatnonzero(foldable):
        reasons[i] = (
            f"theta_deg - alpha_deg = {theta[i] - alpha[i]:.3f} deg is out of the support's reach"
        )
    alpha_safe = np.where(foldable, theta, alpha)
    movers = inverse(x, y, alpha_safe, theta, rig.geometry)
    targets = np.column_stack([movers.dx_mm, movers.dyf_mm, movers.dym_mm])
    targets[foldable] = np.nan
    limits = check_movers(rig.workspace, targets[:, 0], targets[:, 1], targets[:, 2], theta)
    for k, refusal in enumerate(limits):
        if refusal is not None and not reasons[k]:
            reasons[k] = refusal.reason
    return targets, reasons


def _solve_waypoints(rig: Rig, points: list[MatrixPoint]) -> tuple[list[np.ndarray], list[str]]:
    """Each point's waypoints as mover targets ((k, 3), k = 0 without), and why a point
    is refused for one of them ('' when every waypoint is reachable)."""
    via: list[np.ndarray] = []
    reasons: list[str] = []
    for p in points:
        if not p.waypoints:
            via.append(np.zeros((0, 3)))
            reasons.append("")
            continue
        x, y, alpha = (np.array([getattr(w, a) for w in p.waypoints]) for a in POSE_AXES)
        targets, why = _solve_poses(rig, x, y, alpha, np.full(len(x), p.theta_deg))
        bad = next((k for k, r in enumerate(why) if r), None)
        via.append(targets)
        if bad is None:
            reasons.append("")
            continue
        w = p.waypoints[bad]
        reasons.append(
            f"its waypoint x_mm={w.x_mm:g}, y_mm={w.y_mm:g}, alpha_deg={w.alpha_deg:g} "
            f"(line {w.origin.line}): {why[bad]}"
        )
    return via, reasons


def plan_matrix(
    matrix: ExpandedMatrix,
    rig: Rig,
    order: Order = "as-written",
    approach: Approach | None = None,
    gate: MoveGate | None = None,
    detour_searches: int = MAX_DETOUR_SEARCHES,
) -> Plan:
    """Plan every point of an expanded matrix on a rig: limits, the route checked whole,
    steps, times. `approach` is the runner's backlash compensation (default positive);
    `detour_searches` as `plan_route`'s.

    Raises cts_core.CtsCoreError when the rig has no collision envelope: then no
    move can be checked, and none is allowed.
    """
    approach = approach or Approach()
    gate = gate or MoveGate(rig)
    points = matrix.points
    targets, reasons = _solve(rig, points)
    via, via_reasons = _solve_waypoints(rig, points)
    reasons = [r or w for r, w in zip(reasons, via_reasons, strict=True)]
    ok = np.array([not r for r in reasons], dtype=bool)
    written = list(range(len(points)))
    sequence = shortest_sequence(matrix, rig, targets, ok) if order == "shortest" else written
    start = park_steps(rig)
    stops = _stops(points, sequence, targets, ok, via)
    route = plan_route(stops, rig, approach, start, None, gate, detour_searches=detour_searches)
    written_s = route.total_move_s
    if order == "shortest":
        written_s = plan_route(
            _stops(points, written, targets, ok, via), rig, approach, start, None, gate
        ).total_move_s
        if route.total_move_s > written_s:
            # The reordering minimises the moves between points; the legs it does not see
            # (approach waypoints, the way back to park) can make it lose: never worse than
            # the order given.
            sequence = written
            route = plan_route(
                _stops(points, written, targets, ok, via), rig, approach, start, None, gate
            )
    finite = np.where(np.isfinite(targets), targets, 0.0)
    steps = to_steps(
        Movers(dx_mm=finite[:, 0], dyf_mm=finite[:, 1], dym_mm=finite[:, 2], beta_deg=0.0),
        rig.steps_per_mm,
    )
    dx_steps, dyf_steps, dym_steps = (
        np.asarray(s) for s in (steps.dx_steps, steps.dyf_steps, steps.dym_steps)
    )
    legs = route.by_point
    sides = directions(approach, rig, targets)
    planned = []
    for i in sequence:
        key = (points[i].run, points[i].index)
        refusal = route.refused.get(key)
        reason = reasons[i] or (refusal.reason if refusal else "")
        planned.append(
            PlannedPoint(
                point=points[i],
                movers_mm=(float(targets[i, 0]), float(targets[i, 1]), float(targets[i, 2])),
                steps=(int(dx_steps[i]), int(dyf_steps[i]), int(dym_steps[i])),
                status="refused" if reason else "ok",
                reason=reason,
                legs=legs.get(key, ()),
                refusal=None if refusal is None else refusal.check,
                approach=_t3(sides[i]),
                approach_note="" if reason else direction_note(approach, _t3(sides[i])),
                waypoints_mm=tuple(_m3(row) for row in via[i]),
            )
        )
    return Plan(
        campaign=matrix.campaign,
        rig=rig.name,
        order=order,
        points=tuple(planned),
        route=route,
        written_order_move_s=written_s,
        tunnel_times=matrix.tunnel_times_on(rig),
        park_mm=rig.park_mm,
    )


def _t3(row: np.ndarray) -> tuple[int, int, int]:
    return (int(row[0]), int(row[1]), int(row[2]))


def _m3(row: np.ndarray) -> Movers3:
    return (float(row[0]), float(row[1]), float(row[2]))


def _stops(
    points: list[MatrixPoint],
    sequence: list[int],
    targets: np.ndarray,
    ok: np.ndarray,
    via: list[np.ndarray],
) -> Stops:
    return Stops.build(
        keys=[(points[i].run, points[i].index) for i in sequence],
        theta_deg=[points[i].theta_deg for i in sequence],
        target_mm=targets[sequence],
        allowed=ok[sequence],
        via_mm=[via[i] for i in sequence],
    )


def plan_or_exit(
    inputs: Inputs, order: Order, approach: Approach | None = None, gate: MoveGate | None = None
) -> Plan:
    """`plan_matrix` for a command: a rig the checks cannot use is invalid input (exit 2).
    `gate`: the one the runner will ask too, so that it answers the plan's legs from memory."""
    from cts_core.errors import CtsCoreError

    try:
        return plan_matrix(inputs.matrix, inputs.rig, order, approach, gate)
    except CtsCoreError as exc:  # e.g. a rig without a collision envelope
        raise InvalidInput(f"{inputs.rig_path}: {exc}") from None


def refusal_problems(plan: Plan, file: Path, numbered: bool = True) -> list[Problem]:
    """Each refused point as a FILE:LINE:COLUMN problem at the place it was written; one
    pose refused for the same reason in several runs (a Mach list, repeats) is one
    problem naming them all. `numbered=False` leaves out the points' indices (the
    matrix was read without some of its parts, so they are not the file's)."""
    problems = [Problem(str(file), 0, 0, problem) for problem in plan.park_problems]
    groups: dict[tuple[object, ...], list[MatrixPoint]] = {}
    for p in plan.points:
        if not p.ok:
            m = p.point
            groups.setdefault((m.origin, m.x_mm, m.y_mm, m.alpha_deg, p.reason), []).append(m)
    for (_, x, y, alpha, reason), points in groups.items():
        pose = f"x_mm={x:g}, y_mm={y:g}, alpha_deg={alpha:g}"
        where = _where(points, numbered)
        problems.append(points[0].origin.problem(f"{where} ({pose}) refused: {reason}"))
    return problems


def _where(points: list[MatrixPoint], numbered: bool) -> str:
    """`run R1 point 2`, `runs R1-M0.6, R1-M0.8 point 2`, `run R1 points 2 and 5`, ..."""
    runs: dict[str, list[int]] = {}
    for m in points:
        runs.setdefault(m.run, []).append(m.index)
    names = ", ".join(runs)
    label = f"run {names}" if len(runs) == 1 else f"runs {names}"
    if not numbered:
        return label
    indices = set(map(tuple, runs.values()))
    if len(indices) == 1:
        (same,) = indices
        return f"{label} {_points(list(same))}"
    return "; ".join(f"run {run} {_points(ix)}" for run, ix in runs.items())


def _points(indices: list[int]) -> str:
    if len(indices) == 1:
        return f"point {indices[0]}"
    return f"points {', '.join(map(str, indices[:-1]))} and {indices[-1]}"

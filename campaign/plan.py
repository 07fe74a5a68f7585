"""The dry run of a matrix: every point through the inverse kinematics, every check,
whole steps, and the time each move takes. No hardware is touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from cts_core.detour import find_detour
from cts_core.kinematics import Movers, inverse
from cts_core.limits import check_movers
from cts_core.motion import move_time_s
from cts_core.paths import NOT_CHECKED, PATH_UNSAFE, UNPROVEN, check_plan, path_clearance
from cts_core.rig import Rig
from cts_core.scene import scene_for
from cts_core.steps import to_steps
from schemas.expand import ExpandedMatrix, MatrixPoint

from .ordering import shortest_order

Order = Literal["as-written", "shortest"]
PARK = -1  # a stop at the rig's park position in a route


@dataclass(frozen=True)
class PlannedPoint:
    point: MatrixPoint
    dx_mm: float
    dyf_mm: float
    dym_mm: float
    dx_steps: int
    dyf_steps: int
    dym_steps: int
    move_s: float  # the move into this point from the previous point visited (0 if refused)
    status: Literal["ok", "refused"]
    reason: str
    min_clearance_mm: float  # least clearance along the move into this point (NaN: not checked)
    nearest: str  # the pair of parts nearest on that move, e.g. "store nose / lower wall"

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def movers_mm(self) -> tuple[float, float, float]:
        return (self.dx_mm, self.dyf_mm, self.dym_mm)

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
            "dx_mm": _finite(self.dx_mm),
            "dyf_mm": _finite(self.dyf_mm),
            "dym_mm": _finite(self.dym_mm),
            "dx_steps": self.dx_steps if np.isfinite(self.dx_mm) else None,
            "dyf_steps": self.dyf_steps if np.isfinite(self.dyf_mm) else None,
            "dym_steps": self.dym_steps if np.isfinite(self.dym_mm) else None,
            "move_s": self.move_s,
            "settle_s": p.settle_s,
            "min_clearance_mm": _finite(self.min_clearance_mm),
            "nearest": self.nearest,
            "status": self.status,
            "reason": self.reason,
            "source": str(p.origin),
        }


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


@dataclass(frozen=True)
class Plan:
    campaign: str
    rig: str
    order: Order
    points: tuple[PlannedPoint, ...]
    park_move_s: float  # the moves to the park position: before each theta change, and at the end
    written_order_move_s: float  # total move time had the points been taken as written
    park_min_clearance_mm: float = float("nan")  # least clearance of the moves to park
    park_problems: tuple[str, ...] = ()  # unsafe moves to park; empty when all are safe

    @property
    def refused(self) -> int:
        return sum(1 for p in self.points if not p.ok)

    @property
    def safe(self) -> bool:
        """Every point reachable along a checked path, and every move to park too."""
        return self.refused == 0 and not self.park_problems

    @property
    def total_move_s(self) -> float:
        return sum(p.move_s for p in self.points) + self.park_move_s

    @property
    def total_s(self) -> float:
        return self.total_move_s + sum(p.point.settle_s for p in self.points if p.ok)

    def as_json(self) -> dict[str, object]:
        return {
            "campaign": self.campaign,
            "rig": self.rig,
            "order": self.order,
            "points": [p.as_json() for p in self.points],
            "total_move_s": self.total_move_s,
            "total_s": self.total_s,
            "park_move_s": self.park_move_s,
            "park_min_clearance_mm": _finite(self.park_min_clearance_mm),
            "park_problems": list(self.park_problems),
            "written_order_move_s": self.written_order_move_s,
            "refused": self.refused,
        }


def _solve(rig: Rig, points: list[MatrixPoint]) -> tuple[np.ndarray, list[str]]:
    """Mover targets (N, 3) and a refusal reason per point ('' when reachable)."""
    n = len(points)
    x = np.fromiter((p.x_mm for p in points), float, n)
    y = np.fromiter((p.y_mm for p in points), float, n)
    alpha = np.fromiter((p.alpha_deg for p in points), float, n)
    theta = np.fromiter((p.theta_deg for p in points), float, n)
    reasons = [""] * n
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
    for i, refusal in enumerate(check_movers(rig.workspace, *targets.T, theta)):
        if refusal is not None and not reasons[i]:
            reasons[i] = refusal.reason
    return targets, reasons


def _limits(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    return np.array(rig.speed_limits_mm_s), np.array(rig.accel_limits_mm_s2)


def _runs_in_order(points: list[MatrixPoint], sequence: list[int]) -> list[list[int]]:
    """The visiting sequence cut where the run changes."""
    runs: list[list[int]] = []
    for i in sequence:
        if not runs or points[runs[-1][0]].run != points[i].run:
            runs.append([])
        runs[-1].append(i)
    return runs


def _via_park(points: list[MatrixPoint], runs: list[list[int]], r: int) -> bool:
    """Whether run r starts from the park position: the first run, and every theta change."""
    return r == 0 or points[runs[r][0]].theta_deg != points[runs[r - 1][0]].theta_deg


def _shortest(matrix: ExpandedMatrix, rig: Rig, targets: np.ndarray, ok: np.ndarray) -> list[int]:
    """Written order of runs; within each run, one pass reordered, every pass in that order."""
    points = matrix.points
    v, a = _limits(rig)
    park = np.array(rig.park_mm)
    sequence: list[int] = []
    start = 0
    position = park
    previous_theta: float | None = None
    for run in matrix.runs:
        run_idx = list(range(start, start + len(run.points)))
        start += len(run.points)
        if run.theta_deg != previous_theta:
            position = park
        previous_theta = run.theta_deg
        per_pass = len(run.points) // run.repeat
        first = run_idx[:per_pass]
        reachable = [i for i in first if ok[i]]
        best = shortest_order(position, targets[reachable], v, a)
        offsets = [
            i - run_idx[0] for i in [reachable[k] for k in best] + [i for i in first if not ok[i]]
        ]
        sequence += [
            run_idx[0] + rep * per_pass + off for rep in range(run.repeat) for off in offsets
        ]
        kept = [i for i in sequence[-len(run_idx) :] if ok[i]]
        if kept:
            position = targets[kept[-1]]
    assert sorted(sequence) == list(range(len(points)))
    return sequence


def _route(points: list[MatrixPoint], sequence: list[int], ok: np.ndarray) -> list[int]:
    """Stops in visiting order: park, the kept points, park before each theta change, park."""
    route = [PARK]
    runs = _runs_in_order(points, sequence)
    for r, idx in enumerate(runs):
        if r > 0 and _via_park(points, runs, r) and route[-1] != PARK:
            route.append(PARK)
        route += [i for i in idx if ok[i]]
    if route[-1] != PARK or len(route) == 1:
        route.append(PARK)
    return route


def _route_times(route: list[int], targets: np.ndarray, rig: Rig) -> tuple[dict[int, float], float]:
    """Move time into every point of the route, and the total of the moves into park."""
    park = np.array(rig.park_mm)
    path = np.array([park if stop == PARK else targets[stop] for stop in route])
    v, a = _limits(rig)
    times = move_time_s(np.diff(path, axis=0), v, a) if len(path) > 1 else np.zeros(0)
    into: dict[int, float] = {}
    park_s = 0.0
    for stop, t in zip(route[1:], times, strict=True):
        if stop == PARK:
            park_s += float(t)
        else:
            into[stop] = float(t)
    return into, park_s


@dataclass
class _Clearances:
    """The collision checks of a whole plan, per point in the expanded order."""

    min_clearance_mm: np.ndarray
    nearest: list[str]
    park_min_clearance_mm: float = float("inf")
    park_problems: list[str] = field(default_factory=list)


MAX_DETOUR_SEARCHES = 50  # a detour search costs tens of ms; enough to guide the engineer


def _check_paths(
    rig: Rig, points: list[MatrixPoint], targets: np.ndarray, ok: np.ndarray,
    reasons: list[str], sequence: list[int],
) -> _Clearances:  # fmt: skip
    """Check every move of the route, run by run (theta is fixed within a run).

    A point refused here is never moved to; the next move starts from the last
    point kept (cts_core.paths.check_plan). Updates `ok` and `reasons` in place.
    Runs start at park (the first, and after a theta change: the pose at park
    is checked at the new theta) or where the previous run ended.
    """
    scene = scene_for(rig)
    result = _Clearances(np.full(len(points), np.nan), [""] * len(points))
    runs = _runs_in_order(points, sequence)
    park = np.array(rig.park_mm)
    position = park
    searches = 0
    for r, idx in enumerate(runs):
        theta = points[idx[0]].theta_deg
        if _via_park(points, runs, r):
            position = park
        pts = np.where(np.isfinite(targets[idx]), targets[idx], 0.0)
        checked = check_plan(scene, position, pts, theta, allowed=ok[idx], return_home=False)
        moves = checked.moves
        for k, i in enumerate(idx):
            result.min_clearance_mm[i] = moves.min_clearance_mm[k]
            if moves.status[k] != NOT_CHECKED:
                result.nearest[i] = moves.nearest(k)
            if not ok[i] or not checked.refused[k]:
                continue
            ok[i] = False
            reasons[i] = moves.reason(k)
            if moves.status[k] in (PATH_UNSAFE, UNPROVEN) and searches < MAX_DETOUR_SEARCHES:
                searches += 1
                frm = int(checked.from_index[k])
                begin = position if frm < 0 else pts[frm]
                detour = find_detour(scene, rig.workspace, begin, pts[k], theta)
                if detour.kind == "detour":
                    reasons[i] = detour.reason
        kept = [i for i in idx if ok[i]]
        if kept:
            position = targets[kept[-1]]
        if r == len(runs) - 1 or _via_park(points, runs, r + 1):
            back = path_clearance(scene, position, park, theta)
            result.park_min_clearance_mm = min(
                result.park_min_clearance_mm, float(back.min_clearance_mm[0])
            )
            if not back.safe[0]:
                run = points[idx[0]].run
                result.park_problems.append(f"run {run}, the move to park: {back.reason(0)}")
    return result


def plan_matrix(matrix: ExpandedMatrix, rig: Rig, order: Order = "as-written") -> Plan:
    """Plan every point of an expanded matrix on a rig: limits, collisions, steps, times.

    Raises cts_core.CtsCoreError when the rig has no collision envelope: then no
    move can be checked, and none is allowed.
    """
    points = matrix.points
    targets, reasons = _solve(rig, points)
    ok = np.array([not r for r in reasons], dtype=bool)
    written = list(range(len(points)))
    sequence = _shortest(matrix, rig, targets, ok) if order == "shortest" else written
    limits_ok = ok.copy()
    clearances = _check_paths(rig, points, targets, ok, reasons, sequence)
    move_into, park_s = _route_times(_route(points, sequence, ok), targets, rig)
    if order == "shortest":
        written_into, written_park_s = _route_times(
            _route(points, written, limits_ok), targets, rig
        )
        written_s = sum(written_into.values()) + written_park_s
    else:
        written_s = sum(move_into.values()) + park_s

    finite = np.where(np.isfinite(targets), targets, 0.0)
    steps = to_steps(
        Movers(dx_mm=finite[:, 0], dyf_mm=finite[:, 1], dym_mm=finite[:, 2], beta_deg=0.0),
        rig.steps_per_mm,
    )
    planned = [
        PlannedPoint(
            point=points[i],
            dx_mm=float(targets[i, 0]),
            dyf_mm=float(targets[i, 1]),
            dym_mm=float(targets[i, 2]),
            dx_steps=int(steps.dx_steps[i]),
            dyf_steps=int(steps.dyf_steps[i]),
            dym_steps=int(steps.dym_steps[i]),
            move_s=move_into.get(i, 0.0),
            status="ok" if ok[i] else "refused",
            reason=reasons[i],
            min_clearance_mm=float(clearances.min_clearance_mm[i]),
            nearest=clearances.nearest[i],
        )
        for i in sequence
    ]
    return Plan(
        campaign=matrix.campaign,
        rig=rig.name,
        order=order,
        points=tuple(planned),
        park_move_s=park_s,
        written_order_move_s=written_s,
        park_min_clearance_mm=clearances.park_min_clearance_mm,
        park_problems=tuple(clearances.park_problems),
    )

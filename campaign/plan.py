"""The dry run of a matrix: every point through the inverse kinematics, every check,
whole steps, and the time each move takes. No hardware is touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from cts_core.kinematics import Movers, inverse
from cts_core.limits import check_movers
from cts_core.motion import move_time_s
from cts_core.rig import Rig
from cts_core.steps import to_steps
from schemas.expand import ExpandedMatrix, MatrixPoint

from .ordering import shortest_order

Order = Literal["as-written", "shortest"]
HOME_MOVERS_MM = (0.0, 0.0, 0.0)  # the movers' zero: X at its start, both Y at mid-course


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
    return_move_s: float  # from the last point back to home
    written_order_move_s: float  # total move time had the points been taken as written
    notes: tuple[str, ...] = field(default=())

    @property
    def refused(self) -> int:
        return sum(1 for p in self.points if not p.ok)

    @property
    def total_move_s(self) -> float:
        return sum(p.move_s for p in self.points) + self.return_move_s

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
            "return_move_s": self.return_move_s,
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
    v = np.array([a.max_speed_mm_s for a in rig.axes])
    a = np.array([a.max_accel_mm_s2 for a in rig.axes])
    return v, a


def _move_times(path_mm: np.ndarray, rig: Rig) -> np.ndarray:
    """Durations of the moves between consecutive rows of path_mm (K, 3) -> (K - 1,)."""
    if len(path_mm) < 2:
        return np.zeros(0)
    v, a = _limits(rig)
    return move_time_s(np.diff(path_mm, axis=0), v, a)


def _visit_order(
    matrix: ExpandedMatrix, targets: np.ndarray, ok: np.ndarray, rig: Rig, order: Order
):
    """Indices into the expanded point list, in the order they will be visited."""
    indices: list[int] = []
    start = 0
    position = np.array(HOME_MOVERS_MM)
    v, a = _limits(rig)
    for run in matrix.runs:
        run_idx = list(range(start, start + len(run.points)))
        start += len(run.points)
        if order == "shortest":
            per_pass = len(run.points) // run.repeat
            first = run_idx[:per_pass]
            reachable = [i for i in first if ok[i]]
            best = shortest_order(position, targets[reachable], v, a)
            pass_order = [reachable[k] for k in best] + [i for i in first if not ok[i]]
            offsets = [i - run_idx[0] for i in pass_order]
            run_idx = [
                run_idx[0] + rep * per_pass + off for rep in range(run.repeat) for off in offsets
            ]
        indices.extend(run_idx)
        visited = [i for i in run_idx if ok[i]]
        if visited:
            position = targets[visited[-1]]
    return indices


def _total_move_s(order: list[int], targets: np.ndarray, ok: np.ndarray, rig: Rig) -> float:
    home = np.array([HOME_MOVERS_MM])
    path = np.vstack([home, targets[[i for i in order if ok[i]]], home])
    return float(_move_times(path, rig).sum())


def plan_matrix(matrix: ExpandedMatrix, rig: Rig, order: Order = "as-written") -> Plan:
    """Plan every point of an expanded matrix on a rig."""
    points = matrix.points
    targets, reasons = _solve(rig, points)
    ok = np.array([not r for r in reasons], dtype=bool)
    written = list(range(len(points)))
    sequence = _visit_order(matrix, targets, ok, rig, order) if order == "shortest" else written

    home = np.array([HOME_MOVERS_MM])
    visited = [i for i in sequence if ok[i]]
    times = _move_times(np.vstack([home, targets[visited], home]), rig)
    move_into = dict(zip(visited, times[:-1], strict=True))
    return_s = float(times[-1]) if len(times) else 0.0

    safe = np.where(np.isfinite(targets), targets, 0.0)
    steps = to_steps(
        Movers(dx_mm=safe[:, 0], dyf_mm=safe[:, 1], dym_mm=safe[:, 2], beta_deg=0.0),
        rig.steps_per_mm,
    )
    planned = []
    for i in sequence:
        planned.append(
            PlannedPoint(
                point=points[i],
                dx_mm=float(targets[i, 0]),
                dyf_mm=float(targets[i, 1]),
                dym_mm=float(targets[i, 2]),
                dx_steps=int(steps.dx_steps[i]),
                dyf_steps=int(steps.dyf_steps[i]),
                dym_steps=int(steps.dym_steps[i]),
                move_s=float(move_into.get(i, 0.0)),
                status="ok" if ok[i] else "refused",
                reason=reasons[i],
            )
        )
    written_s = (
        return_s + sum(move_into.values())
        if order == "as-written"
        else _total_move_s(written, targets, ok, rig)
    )
    return Plan(
        campaign=matrix.campaign,
        rig=rig.name,
        order=order,
        points=tuple(planned),
        return_move_s=return_s,
        written_order_move_s=written_s,
    )

"""The route: every leg the rig will move, in order, made in one place and checked whole.

`plan_route` turns stops (the points to visit, in visiting order, with their
mover targets) into legs. Each leg is one synchronised move between whole-step
counts, with its purpose, the point it serves, its move time and its path
clearance. The plan (`cts plan`, `cts validate`, `cts envelope`, the
analysis's planned times) is this route from the park position; the runner
executes a route from the movers' real step counts, and makes a new one with
the same function whenever reality departs from it (a repeat, a retry, a
skip, a resume). So what is planned, checked and shown is what is commanded.

The legs of one point, in order:
- `detour`: to each of its waypoints, in order, where the matrix gives any;
- `approach` (or `backoff` on a repeated attempt): to a waypoint short of the
  target on every mover that would otherwise arrive from the wrong side for
  backlash compensation (campaign.planning.approach: a mover whose target has
  no room on the written side, at a stroke's end, approaches from the other);
  only where needed;
- `point`: onto the target; its step counts include the backlash overshoot
  (the nut leads the carriage by half the backlash).
Between runs with different sting tip angles a `theta-change` leg goes to
park at the old theta (the sting is changed there); a last `park` leg ends
the route. Detours are never invented: an unsafe leg refuses its point, with
the detour that would work named in the reason, and the waypoint item that takes
it; a point with waypoints before it in the matrix (`{waypoint: {...}}`) is
reached through them, a `detour` leg to each, before its approach (none on a
repeat from the point itself). `overshoot` is a reserved purpose no route makes.

A point is refused when any of its legs is unsafe; the next point's legs then
start from the last point kept, as the rig would. Park and theta-change legs
that are unsafe are problems of the route (nothing to drop would fix them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from campaign.planning.approach import Approach, directions, nut_targets_mm, waypoints
from cts_core.detour import find_detour
from cts_core.gate import MoveCheck, MoveGate, MoveKey, Steps3
from cts_core.motion import move_time_s
from cts_core.rig import Rig
from cts_core.scene import scene_for
from cts_core.steps import StepsPerMm, movers_to_step_rows, step_rows_to_movers
from schemas.expand import PointKey as PointKey  # a point by name (run, index)

Purpose = Literal["park", "point", "approach", "overshoot", "backoff", "detour", "theta-change"]
MAX_DETOUR_SEARCHES = 50  # a detour search costs tens of ms; enough to guide the engineer


@dataclass(frozen=True, slots=True)
class Leg:
    """One move of the route: whole-step counts at both ends, at one sting tip angle."""

    seq: int  # position in the route, from 0
    purpose: Purpose
    point: PointKey | None  # the point it serves; None for park and theta-change legs
    theta_deg: float
    start_steps: Steps3
    end_steps: Steps3
    move_s: float  # synchronised trapezoid move time (cts_core.motion)
    check: MoveCheck | None  # None: not checked (a timing-only route)

    @property
    def ok(self) -> bool:
        return self.check is None or self.check.ok

    @property
    def min_clearance_mm(self) -> float:
        c = None if self.check is None else self.check.min_clearance_mm
        return float("nan") if c is None else c

    @property
    def key(self) -> MoveKey:
        return (self.start_steps, self.end_steps, self.theta_deg)

    def as_json(self) -> dict[str, object]:
        clearance = self.min_clearance_mm
        return {
            "seq": self.seq,
            "purpose": self.purpose,
            "dx_steps": self.end_steps[0],
            "dyf_steps": self.end_steps[1],
            "dym_steps": self.end_steps[2],
            "move_s": self.move_s,
            "min_clearance_mm": clearance if np.isfinite(clearance) else None,
            "nearest": "" if self.check is None else self.check.nearest,
            "theta_deg": self.theta_deg,
            "from_steps": list(self.start_steps),
        }


@dataclass(frozen=True)
class Stops:
    """The points to visit, in visiting order, as arrays (one row a point)."""

    keys: Sequence[PointKey]
    theta_deg: np.ndarray  # (N,)
    target_mm: np.ndarray  # (N, 3) carriage targets; NaN where unreachable
    allowed: np.ndarray  # (N,) False: refused before routing (limits); never moved to
    again: np.ndarray  # (N,) True: a repeated attempt, which backs every mover off first
    # Per stop, the waypoints moved through on the way to it ((k, 3) mover targets, k = 0
    # without): the `detour` legs, taken unless the movers are at the point already.
    via_mm: Sequence[np.ndarray] = ()

    @classmethod
    def build(
        cls,
        keys: Sequence[PointKey],
        theta_deg: Sequence[float],
        target_mm: Sequence[Sequence[float]] | np.ndarray,
        allowed: Sequence[bool] | np.ndarray,
        again: Sequence[bool] | np.ndarray | None = None,
        via_mm: Sequence[Sequence[Sequence[float]] | np.ndarray] | None = None,
    ) -> Stops:
        n = len(keys)
        targets = np.asarray(target_mm, dtype=np.float64).reshape(n, 3)
        via = [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in via_mm or [()] * n]
        return cls(
            keys=list(keys),
            theta_deg=np.asarray(theta_deg, dtype=np.float64).reshape(n),
            target_mm=targets,
            allowed=np.asarray(allowed, dtype=bool).reshape(n) & np.isfinite(targets).all(axis=1),
            again=np.zeros(n, dtype=bool) if again is None else np.asarray(again, dtype=bool),
            via_mm=via,
        )


@dataclass(frozen=True)
class Refusal:
    """Why the route refuses a point: the unsafe leg's purpose first, and its verdict."""

    reason: str
    check: MoveCheck


@dataclass(frozen=True)
class Route:
    legs: tuple[Leg, ...]
    refused: dict[PointKey, Refusal] = field(default_factory=dict)
    problems: tuple[str, ...] = ()  # unsafe park and theta-change legs

    @cached_property
    def by_point(self) -> dict[PointKey, tuple[Leg, ...]]:
        out: dict[PointKey, list[Leg]] = {}
        for leg in self.legs:
            if leg.point is not None:
                out.setdefault(leg.point, []).append(leg)
        return {k: tuple(v) for k, v in out.items()}

    @property
    def park_legs(self) -> tuple[Leg, ...]:
        return tuple(leg for leg in self.legs if leg.point is None)

    @property
    def total_move_s(self) -> float:
        return float(sum(leg.move_s for leg in self.legs))

    @property
    def safe(self) -> bool:
        return not self.refused and not self.problems


@dataclass
class _Layout:
    """The legs for one choice of kept points, as arrays (before any check)."""

    kept: np.ndarray  # indices into the stops, in visiting order
    approach_start: np.ndarray  # (K, 3) steps
    via: np.ndarray  # (K, 3) steps
    has_via: np.ndarray  # (K,)
    point_start: np.ndarray  # (K, 3) steps
    point_end: np.ndarray  # (K, 3) steps
    first_of_segment: np.ndarray  # (K,) the point starts from park or from the start
    park_legs: list[tuple[int, Purpose, Steps3, Steps3, float]]  # (after kept k, ...)
    # Per kept point, its detour legs (start, end steps) through its waypoints, in order.
    detours: list[list[tuple[Steps3, Steps3]]] = field(default_factory=list)


def _layout(
    stops: Stops,
    kept_mask: np.ndarray,
    rig: Rig,
    approach: Approach,
    start: np.ndarray,
    mounted_theta_deg: float | None,
    end_at_park: bool = True,
) -> _Layout:
    scale = rig.steps_per_mm
    park = np.array(park_steps(rig), dtype=np.int64)
    kept = np.flatnonzero(kept_mask)
    theta = stops.theta_deg[kept]
    target = stops.target_mm[kept]
    k = len(kept)
    first = np.ones(k, dtype=bool)
    first[1:] = theta[1:] != theta[:-1]
    park_legs: list[tuple[int, Purpose, Steps3, Steps3, float]] = []
    start_t = _t(start)
    begin = start
    if k and mounted_theta_deg is not None and theta[0] != mounted_theta_deg:
        park_legs.append((-1, "theta-change", start_t, _t(park), mounted_theta_deg))
        begin = park
    elif not k and mounted_theta_deg is not None:
        park_legs.append((-1, "park", start_t, _t(park), mounted_theta_deg))
    direction = directions(approach, rig, target)  # per mover: the side with room
    end = movers_to_step_rows(nut_targets_mm(approach, rig, target, direction), scale)
    # Where each point's nut and carriage come from: the previous point kept, or, at a
    # segment's first point, the route's start (park after a theta change). Where only
    # the nut is known, the carriage is taken to be there too (the safe assumption).
    nut_from = np.empty((k, 3), dtype=np.int64)
    carriage_from = np.empty((k, 3), dtype=np.float64)
    if k:
        nut_from[1:], carriage_from[1:] = end[:-1], target[:-1]
        nut_from[0], carriage_from[0] = begin, step_rows_to_movers(begin, scale)
        later = first.copy()
        later[0] = False
        nut_from[later], carriage_from[later] = park, step_rows_to_movers(park, scale)
    detours = _detours(stops, kept, nut_from, carriage_from, end, scale)
    via_mm, has_via = waypoints(approach, carriage_from, target, stops.again[kept], direction)
    via = movers_to_step_rows(via_mm, scale)
    point_start = np.where(has_via[:, None], via, nut_from)
    for j in range(k):
        last_of_segment = j == k - 1 or first[j + 1]
        if last_of_segment and (end_at_park or j < k - 1):
            purpose: Purpose = "park" if j == k - 1 else "theta-change"
            park_legs.append((j, purpose, _t(end[j]), _t(park), float(theta[j])))
    return _Layout(kept, nut_from, via, has_via, point_start, end, first, park_legs, detours)


def _detours(
    stops: Stops,
    kept: np.ndarray,
    nut_from: np.ndarray,
    carriage_from: np.ndarray,
    end: np.ndarray,
    scale: StepsPerMm,
) -> list[list[tuple[Steps3, Steps3]]]:
    """Each kept point's detour legs through its waypoints, from where its nut comes from;
    `nut_from` and `carriage_from` are moved on to the last waypoint (the carriage taken to
    be there, as after park). None for a repeat from the point itself: nothing to go round."""
    detours: list[list[tuple[Steps3, Steps3]]] = []
    for j, stop in enumerate(kept):
        wps = stops.via_mm[stop] if len(stops.via_mm) else np.zeros((0, 3))
        at_point = bool(stops.again[stop]) and bool((nut_from[j] == end[j]).all())
        if not len(wps) or at_point:
            detours.append([])
            continue
        rows = movers_to_step_rows(wps, scale)
        ends = [_t(r) for r in rows]
        detours.append(list(zip([_t(nut_from[j]), *ends[:-1]], ends, strict=True)))
        nut_from[j] = rows[-1]
        carriage_from[j] = step_rows_to_movers(rows[-1], scale)
    return detours


def park_steps(rig: Rig) -> Steps3:
    """The park position in whole steps: where every plan starts and ends."""
    return _t(movers_to_step_rows(np.array(rig.park_mm, dtype=np.float64), rig.steps_per_mm))


def _t(row: np.ndarray) -> Steps3:
    return (int(row[0]), int(row[1]), int(row[2]))


def _point_keys(
    layout: _Layout, stops: Stops
) -> tuple[list[MoveKey], list[MoveKey | None], list[list[MoveKey]]]:
    thetas = stops.theta_deg[layout.kept]
    point_keys: list[MoveKey] = []
    approach_keys: list[MoveKey | None] = []
    detour_keys: list[list[MoveKey]] = []
    for j in range(len(layout.kept)):
        th = float(thetas[j])
        point_keys.append((_t(layout.point_start[j]), _t(layout.point_end[j]), th))
        approach_keys.append(
            (_t(layout.approach_start[j]), _t(layout.via[j]), th) if layout.has_via[j] else None
        )
        detour_keys.append([(a, b, th) for a, b in layout.detours[j]])
    return point_keys, approach_keys, detour_keys


def plan_route(
    stops: Stops,
    rig: Rig,
    approach: Approach,
    start_steps: Steps3,
    mounted_theta_deg: float | None = None,
    gate: MoveGate | None = None,
    end_at_park: bool = True,
    detour_searches: int = MAX_DETOUR_SEARCHES,
) -> Route:
    """Every leg from `start_steps` through the allowed stops, in order, and back to park
    (`end_at_park`; without it the route ends at its last stop: the legs into the next
    pose of a captive trajectory, whose end is not yet known).

    `mounted_theta_deg` is the sting tip on the rig now (None: it is mounted
    at the start, at the first stop's theta). With a `gate` every leg is
    checked and points with an unsafe leg are refused; without one the route
    is for timing only (nothing checked, nothing refused beyond `allowed`).
    `detour_searches`: how many refusals get a detour proposed in their reason (0 for a
    caller that needs only which points are refused: the search is most of the cost).
    """
    start = np.asarray(start_steps, dtype=np.int64).reshape(3)
    kept_mask = stops.allowed.copy()
    refused: dict[PointKey, Refusal] = {}
    searches = 0
    while True:
        layout = _layout(stops, kept_mask, rig, approach, start, mounted_theta_deg, end_at_park)
        if gate is None:
            break
        point_keys, approach_keys, detour_keys = _point_keys(layout, stops)
        wanted = point_keys + [key for key in approach_keys if key is not None]
        wanted += [key for keys in detour_keys for key in keys]
        verdicts = dict(zip(wanted, gate.check_many(wanted), strict=True))
        bad = np.array(
            [
                not verdicts[pk].ok
                or (ak is not None and not verdicts[ak].ok)
                or not all(verdicts[dk].ok for dk in dks)
                for pk, ak, dks in zip(point_keys, approach_keys, detour_keys, strict=True)
            ],
            dtype=bool,
        )
        if not bad.any():
            break
        # A point's legs depend only on the points kept before it: the first bad point
        # of every run of bad points is refused for sure; the others are checked again.
        settled = bad & (layout.first_of_segment | ~np.concatenate(([False], bad[:-1])))
        refuse = np.flatnonzero(settled)
        targets = gate.check_positions([(point_keys[j][1], point_keys[j][2]) for j in refuse])
        for j, target in zip(refuse, targets, strict=True):
            ak, pk = approach_keys[j], point_keys[j]
            purpose = "backoff" if stops.again[layout.kept[j]] else "approach"
            detour = next((dk for dk in detour_keys[j] if not verdicts[dk].ok), None)
            # A target that is itself unsafe is the fact the engineer needs, whatever the
            # waypoint before it does; otherwise the first unsafe leg is named.
            if not target.ok:
                leg_key, leg_purpose, verdict = pk, "point", target
            elif detour is not None:
                leg_key, leg_purpose, verdict = detour, "detour", verdicts[detour]
            elif ak is not None and not verdicts[ak].ok:
                leg_key, leg_purpose, verdict = ak, purpose, verdicts[ak]
            else:
                leg_key, leg_purpose, verdict = pk, "point", verdicts[pk]
            reason = f"{leg_purpose} leg: {verdict.reason}"
            if verdict.between and searches < detour_searches:
                searches += 1
                reason = f"{leg_purpose} leg: {_detour_reason(rig, gate, leg_key, verdict)}"
            refused[stops.keys[layout.kept[j]]] = Refusal(reason, verdict)
            kept_mask[layout.kept[j]] = False
    return _assemble(stops, layout, rig, gate, refused)


def _detour_reason(rig: Rig, gate: MoveGate, key: MoveKey, verdict: MoveCheck) -> str:
    """The verdict, with the detour that would make the leg safe where one is found, and
    how to take it: a waypoint item before the point (the route then goes through it)."""
    begin, end = gate.to_mm(np.array(key[0])), gate.to_mm(np.array(key[1]))
    detour = find_detour(scene_for(rig), rig.workspace, begin, end, key[2])
    if detour.kind != "detour" or detour.via_pose is None:
        return verdict.reason
    x, y, alpha = detour.via_pose
    item = f"{{waypoint: {{x_mm: {x:.1f}, y_mm: {y:.1f}, alpha_deg: {alpha:.2f}}}}}"
    return f"{detour.reason}; to take it, put {item} before this point in its run"


def _assemble(
    stops: Stops,
    layout: _Layout,
    rig: Rig,
    gate: MoveGate | None,
    refused: dict[PointKey, Refusal],
) -> Route:
    """The Leg objects in order, with their move times and verdicts."""
    thetas = stops.theta_deg[layout.kept]
    raw: list[tuple[Purpose, PointKey | None, float, Steps3, Steps3]] = []
    parks: dict[int, list[tuple[Purpose, Steps3, Steps3, float]]] = {}
    for j, purpose, a, b, th in layout.park_legs:
        parks.setdefault(j, []).append((purpose, a, b, th))
    for purpose, a, b, th in parks.get(-1, []):
        if a != b:
            raw.append((purpose, None, th, a, b))
    for j, stop in enumerate(layout.kept):
        key = stops.keys[stop]
        th = float(thetas[j])
        for a, b in layout.detours[j]:
            raw.append(("detour", key, th, a, b))
        if layout.has_via[j]:
            purpose_a: Purpose = "backoff" if stops.again[stop] else "approach"
            raw.append((purpose_a, key, th, _t(layout.approach_start[j]), _t(layout.via[j])))
        raw.append(("point", key, th, _t(layout.point_start[j]), _t(layout.point_end[j])))
        for purpose, a, b, th_park in parks.get(j, []):
            if a != b:
                raw.append((purpose, None, th_park, a, b))
    if raw:
        delta = step_rows_to_movers(
            np.array([r[4] for r in raw]) - np.array([r[3] for r in raw]), rig.steps_per_mm
        )
        speed, accel = np.array(rig.speed_limits_mm_s), np.array(rig.accel_limits_mm_s2)
        times = move_time_s(delta, speed, accel)
    else:
        times = np.zeros(0)
    checks: list[MoveCheck | None] = [None] * len(raw)
    if gate is not None:
        checks = list(gate.check_many([(r[3], r[4], r[2]) for r in raw]))
    legs = tuple(
        Leg(seq, r[0], r[1], r[2], r[3], r[4], float(t), c)
        for seq, (r, t, c) in enumerate(zip(raw, times, checks, strict=True))
    )
    return Route(legs=legs, refused=refused, problems=_problems(legs))


def _problems(legs: tuple[Leg, ...]) -> tuple[str, ...]:
    """Each unsafe park or theta-change leg, named by the run it follows."""
    problems = []
    after = "the start"
    for leg in legs:
        if leg.point is not None:
            after = f"run {leg.point[0]}"
        elif leg.check is not None and not leg.check.ok:
            problems.append(f"{after}, the {leg.purpose} leg to park: {leg.check.reason}")
    return tuple(problems)

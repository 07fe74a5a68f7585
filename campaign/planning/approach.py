"""Backlash compensation: every mover makes its last move towards its target in one direction.

A lead screw with backlash b leaves the carriage b/2 behind the nut, on the
side it came from. Approaching every target from the same side makes that
lag the same every time, so it can be commanded away: the nut goes to the
target plus b/2 in the approach direction and the carriage stops on the
target. Without this the two Y movers can arrive from opposite sides, which
tilts the support and, through the sting's lever, moves the model several
times the backlash.

Where a mover would arrive from the wrong side, the move goes first to a
waypoint `overshoot_mm` short of the target on that mover, then on to the
target (campaign.planning.route makes these the `approach` and `point` legs).

A target within `overshoot_mm` of its stroke's end on the written side has no
room for that waypoint: that mover approaches it from the other side, where
there is room (`directions`; the plan says so). The direction depends on the
target only, so a point is approached the same way on every attempt. What no
side can reach is left to the limits and the gate to refuse.
All functions work on (N, 3) arrays of mover positions, one row a move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cts_core.kinematics import AXIS_NAMES
from cts_core.rig import Rig

Movers3Int = tuple[int, int, int]

_STILL_MM = 1e-6


@dataclass(frozen=True)
class Approach:
    """direction +1 approaches every target moving positive, -1 negative, 0 is off."""

    direction: int = 1
    overshoot_mm: float = 0.5

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"approach direction must be -1, 0 or 1, got {self.direction}")


def _strokes(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    low = np.array([a.stroke_mm.min for a in rig.axes])
    high = np.array([a.stroke_mm.max for a in rig.axes])
    return low, high


def directions(approach: Approach, rig: Rig, target_mm: np.ndarray) -> np.ndarray:
    """The direction (N, 3) each mover finally moves in towards its target: the written
    one, or the opposite where the written side has no room for the waypoint inside the
    stroke and the other side has (a target at a stroke's end). 0 everywhere when off."""
    target = np.asarray(target_mm, dtype=np.float64).reshape(-1, 3)
    d = approach.direction
    result = np.full(target.shape, d, dtype=np.int64)
    if d == 0:
        return result
    low, high = _strokes(rig)
    o = approach.overshoot_mm
    with np.errstate(invalid="ignore"):  # NaN: an unreachable target keeps the written side
        no_room = ~_inside(target - d * o, low, high)
        room_behind = _inside(target + d * o, low, high)
    result[no_room & room_behind] = -d
    return result


def _inside(value: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return (value >= low) & (value <= high)


def waypoints(
    approach: Approach,
    from_mm: np.ndarray,
    target_mm: np.ndarray,
    every_axis: np.ndarray,
    direction: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Where to go first so that every mover finishes moving in its approach direction.

    `from_mm` is where each carriage comes from; `every_axis` (N,) marks a
    repeated attempt, which backs every mover off so that it really approaches
    the point again; `direction` (N, 3) is each mover's (`directions`; default
    the written one everywhere). Returns the waypoints (N, 3) and (N,) whether
    each move needs one (where not, its row is the target).
    """
    frm = np.asarray(from_mm, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target_mm, dtype=np.float64).reshape(-1, 3)
    if approach.direction == 0:
        return target.copy(), np.zeros(len(target), dtype=bool)
    d = np.full(target.shape, approach.direction) if direction is None else direction
    back = ((target - frm) * d < -_STILL_MM) | np.asarray(every_axis, dtype=bool)[:, None]
    via = np.where(back, target - d * approach.overshoot_mm, target)
    return via, back.any(axis=1)


def nut_targets_mm(
    approach: Approach, rig: Rig, target_mm: np.ndarray, direction: np.ndarray | None = None
) -> np.ndarray:
    """Where the nuts go (N, 3) so that the carriages, lagging b/2, stop on the targets;
    `direction` as for `waypoints`."""
    target = np.asarray(target_mm, dtype=np.float64).reshape(-1, 3)
    half = np.array([a.backlash_mm / 2.0 for a in rig.axes])
    low, high = _strokes(rig)
    d = approach.direction if direction is None else direction
    # At a stroke end the nut stays inside the stroke (the carriage stops b/2 short).
    nuts: npt.NDArray[np.float64] = np.clip(target + d * half, low, high)
    return nuts


def direction_note(approach: Approach, direction: Movers3Int) -> str:
    """What the plan says of a point whose movers do not all approach the written way."""
    flipped = [n for n, d in zip(AXIS_NAMES, direction, strict=True) if d != approach.direction]
    if not flipped:
        return ""
    moving = "negative" if approach.direction > 0 else "positive"
    side = "below" if approach.direction > 0 else "above"
    return (
        f"{', '.join(flipped)} approached moving {moving}: no room for the "
        f"{approach.overshoot_mm:g} mm approach {side} the target inside the stroke"
    )

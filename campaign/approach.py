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
target. Both legs pass the safety gate like any other move.
"""

from __future__ import annotations

from dataclasses import dataclass

from cts_core.rig import Rig

Movers3 = tuple[float, float, float]
_STILL_MM = 1e-6


@dataclass(frozen=True)
class Approach:
    """direction +1 approaches every target moving positive, -1 negative, 0 is off."""

    direction: int = 1
    overshoot_mm: float = 0.5

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"approach direction must be -1, 0 or 1, got {self.direction}")


def waypoint(
    approach: Approach, start_mm: Movers3, target_mm: Movers3, every_axis: bool
) -> Movers3 | None:
    """Where to go first so that every mover finishes moving in the approach direction.

    `every_axis` (a repeated attempt) backs every mover off, so that a repeat
    really approaches the point again. None: go straight to the target.
    """
    d = approach.direction
    if d == 0:
        return None
    back = [
        every_axis or (t - s) * d < -_STILL_MM for s, t in zip(start_mm, target_mm, strict=True)
    ]
    if not any(back):
        return None
    via = tuple(
        t - d * approach.overshoot_mm if b else t for t, b in zip(target_mm, back, strict=True)
    )
    return via  # type: ignore[return-value]


def nut_target_mm(approach: Approach, rig: Rig, target_mm: Movers3) -> Movers3:
    """Where the nuts go so that the carriages, lagging b/2, stop on the target."""
    nuts = []
    for t, axis in zip(target_mm, rig.axes, strict=True):
        nut = t + approach.direction * axis.backlash_mm / 2.0
        # At a stroke end the nut stays inside the stroke (the carriage stops b/2 short).
        nuts.append(min(max(nut, axis.stroke_mm.min), axis.stroke_mm.max))
    return tuple(nuts)  # type: ignore[return-value]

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
Both functions work on (N, 3) arrays of mover positions, one row a move.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cts_core.rig import Rig

_STILL_MM = 1e-6


@dataclass(frozen=True)
class Approach:
    """direction +1 approaches every target moving positive, -1 negative, 0 is off."""

    direction: int = 1
    overshoot_mm: float = 0.5

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"approach direction must be -1, 0 or 1, got {self.direction}")


def waypoints(
    approach: Approach, from_mm: np.ndarray, target_mm: np.ndarray, every_axis: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Where to go first so that every mover finishes moving in the approach direction.

    `from_mm` is where each carriage comes from; `every_axis` (N,) marks a
    repeated attempt, which backs every mover off so that it really approaches
    the point again. Returns the waypoints (N, 3) and (N,) whether each move
    needs one (where not, its row is the target).
    """
    frm = np.asarray(from_mm, dtype=np.float64).reshape(-1, 3)
    target = np.asarray(target_mm, dtype=np.float64).reshape(-1, 3)
    d = approach.direction
    if d == 0:
        return target.copy(), np.zeros(len(target), dtype=bool)
    back = ((target - frm) * d < -_STILL_MM) | np.asarray(every_axis, dtype=bool)[:, None]
    via = np.where(back, target - d * approach.overshoot_mm, target)
    return via, back.any(axis=1)


def nut_targets_mm(approach: Approach, rig: Rig, target_mm: np.ndarray) -> np.ndarray:
    """Where the nuts go (N, 3) so that the carriages, lagging b/2, stop on the targets."""
    target = np.asarray(target_mm, dtype=np.float64).reshape(-1, 3)
    half = np.array([a.backlash_mm / 2.0 for a in rig.axes])
    low = np.array([a.stroke_mm.min for a in rig.axes])
    high = np.array([a.stroke_mm.max for a in rig.axes])
    # At a stroke end the nut stays inside the stroke (the carriage stops b/2 short).
    nuts: npt.NDArray[np.float64] = np.clip(target + approach.direction * half, low, high)
    return nuts

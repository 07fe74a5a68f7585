"""Commanded versus measured: what the potentiometers say about one attempt at one point."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from campaign.planning import PlannedPoint
from cts_core.kinematics import Movers3, forward
from cts_core.rig import Rig


@dataclass(frozen=True)
class PoseMovers:
    """A pose and the movers that produce it (mm, deg)."""

    x_mm: float
    y_mm: float
    alpha_deg: float
    dx_mm: float
    dyf_mm: float
    dym_mm: float

    def as_json(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}

    def minus(self, other: PoseMovers) -> PoseMovers:
        return PoseMovers(
            **{k: getattr(self, k) - getattr(other, k) for k in self.__dataclass_fields__}
        )


@dataclass(frozen=True)
class PointResult:
    """One attempt: commanded and measured pose, their difference, and the verdict."""

    planned: PlannedPoint
    attempt: int
    commanded: PoseMovers
    measured: PoseMovers | None  # None when the pose of the measured movers has no solution
    in_tolerance: bool
    move_s: float  # the attempt's motion on the driver's clock
    wall_s: float  # the attempt on the host's clock, moves and settling
    settle_s: float
    samples: int

    @property
    def error(self) -> PoseMovers | None:
        return None if self.measured is None else self.measured.minus(self.commanded)


def commanded_of(planned: PlannedPoint) -> PoseMovers:
    p = planned.point
    return PoseMovers(p.x_mm, p.y_mm, p.alpha_deg, *planned.movers_mm)


def measured_of(rig: Rig, movers_mm: Movers3, theta_deg: float) -> PoseMovers | None:
    """The measured pose is the forward kinematics of the measured movers."""
    try:
        pose = forward(
            float(movers_mm[0]),
            float(movers_mm[1]),
            float(movers_mm[2]),
            float(theta_deg),
            rig.geometry,
        )
    except ValueError:  # the pots read something the support cannot span
        return None
    # Scalar movers give a pose of floats; float() narrows forward's float-or-array type.
    return PoseMovers(float(pose.x_mm), float(pose.y_mm), float(pose.alpha_deg), *movers_mm)


def settled_movers(samples_mm: list[Movers3]) -> Movers3:
    """The movers as measured: the median of the second half of the settle samples.

    The first half is left to the settling transient; the median, unlike the
    mean, ignores an occasional noise spike on an ADC.
    """
    if not samples_mm:
        raise ValueError("no potentiometer samples")
    tail = samples_mm[len(samples_mm) // 2 :]
    dx, dyf, dym = (float(statistics.median(axis)) for axis in zip(*tail, strict=True))
    return dx, dyf, dym


def evaluate(
    rig: Rig,
    planned: PlannedPoint,
    attempt: int,
    samples_mm: list[Movers3],
    move_s: float,
    wall_s: float,
    settle_s: float,
) -> PointResult:
    """In tolerance when the position error (Euclidean, x and y) and the alpha error are
    within the point's tolerance."""
    commanded = commanded_of(planned)
    measured = measured_of(rig, settled_movers(samples_mm), planned.point.theta_deg)
    ok = False
    if measured is not None:
        e = measured.minus(commanded)
        ok = (
            math.hypot(e.x_mm, e.y_mm) <= planned.point.tolerance_position_mm
            and abs(e.alpha_deg) <= planned.point.tolerance_alpha_deg
        )
    return PointResult(
        planned=planned,
        attempt=attempt,
        commanded=commanded,
        measured=measured,
        in_tolerance=ok,
        move_s=move_s,
        wall_s=wall_s,
        settle_s=settle_s,
        samples=len(samples_mm),
    )

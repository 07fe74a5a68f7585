"""Commanded versus measured: what the potentiometers say about one attempt at one point.

The measured pose comes with its standard uncertainty (`cts_core.uncertainty`:
the settled samples' spread, the linearity the rig file's table leaves, the
fitted geometry's covariance) and the verdict by the decision rule: in, out, or
undecided when the uncertainty cannot tell (docs/runner.md, "The verdict").
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from campaign.log import finite_or_none
from campaign.planning import PlannedPoint
from cts_core.kinematics import Movers3, forward
from cts_core.rig import Rig
from cts_core.uncertainty import PoseUncertainty, Verdict, decide, pose_uncertainty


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
    verdict: Verdict  # the decision rule's: in, out, undecided (out when nothing measured)
    move_s: float  # the attempt's motion on the driver's clock
    wall_s: float  # the attempt on the host's clock, moves and settling
    settle_s: float
    samples: int
    uncertainty: PoseUncertainty | None = None  # of `measured` (None when not measured)

    @property
    def error(self) -> PoseMovers | None:
        return None if self.measured is None else self.measured.minus(self.commanded)

    @property
    def in_tolerance(self) -> bool:
        """In tolerance beyond doubt (the decision rule's `in`)."""
        return self.verdict is Verdict.IN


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


def settled_tail(samples_mm: list[Movers3]) -> list[Movers3]:
    """The settle samples a measurement is made of: the second half (the first is left
    to the settling transient)."""
    if not samples_mm:
        raise ValueError("no potentiometer samples")
    return samples_mm[len(samples_mm) // 2 :]


def settled_movers(samples_mm: list[Movers3]) -> Movers3:
    """The movers as measured: the median of the second half of the settle samples.

    The median, unlike the mean, ignores an occasional noise spike on an ADC.
    """
    tail = settled_tail(samples_mm)
    dx, dyf, dym = (float(statistics.median(axis)) for axis in zip(*tail, strict=True))
    return dx, dyf, dym


def sample_sigma(samples_mm: list[Movers3]) -> Movers3 | None:
    """One settled sample's spread per mover (the tail's standard deviation); None for
    fewer than two samples."""
    tail = settled_tail(samples_mm)
    if len(tail) < 2:
        return None
    dx, dyf, dym = (float(statistics.stdev(axis)) for axis in zip(*tail, strict=True))
    return dx, dyf, dym


def measurement_uncertainty(
    rig: Rig, movers_mm: Movers3, theta_deg: float, samples_mm: list[Movers3]
) -> PoseUncertainty:
    """The standard uncertainty of the pose measured from these settle samples."""
    n = len(settled_tail(samples_mm))
    return pose_uncertainty(rig, movers_mm, theta_deg, None, sample_sigma(samples_mm), n)


def evaluate(
    rig: Rig,
    planned: PlannedPoint,
    attempt: int,
    samples_mm: list[Movers3],
    move_s: float,
    wall_s: float,
    settle_s: float,
) -> PointResult:
    """The verdict by the decision rule (cts_core.uncertainty.decide): in when the position
    error (Euclidean, x and y) and the alpha error, each with twice its uncertainty, are
    within the point's tolerance; out when either less twice its uncertainty is beyond it;
    undecided between. Nothing measured (no forward solution) is out."""
    commanded = commanded_of(planned)
    p = planned.point
    movers = settled_movers(samples_mm)
    measured = measured_of(rig, movers, p.theta_deg)
    verdict, uncertainty = Verdict.OUT, None
    if measured is not None:
        e = measured.minus(commanded)
        uncertainty = measurement_uncertainty(rig, movers, p.theta_deg, samples_mm)
        verdict = decide(
            math.hypot(e.x_mm, e.y_mm),
            e.alpha_deg,
            uncertainty,
            p.tolerance_position_mm,
            p.tolerance_alpha_deg,
        )
    return PointResult(
        planned=planned,
        attempt=attempt,
        commanded=commanded,
        measured=measured,
        verdict=verdict,
        move_s=move_s,
        wall_s=wall_s,
        settle_s=settle_s,
        samples=len(samples_mm),
        uncertainty=uncertainty,
    )


def verdict_json(result: PointResult | None) -> bool | str | None:
    """The log's in_tolerance: true, false or "undecided" (the decision rule); None with no
    verdict (skipped, or nothing measured), false for no pose from the movers measured."""
    if result is None:
        return None
    return False if result.measured is None else result.verdict.as_json()


def uncertainty_json(result: PointResult | None) -> dict[str, object] | None:
    """The measured pose's standard uncertainty (cts_core.uncertainty), JSON's finite: as
    `/cts/point` and a trajectory's `/cts/trajectory` records carry it."""
    if result is None or result.uncertainty is None:
        return None
    doc = result.uncertainty.as_json()
    return {k: finite_or_none(v) if isinstance(v, float) else v for k, v in doc.items()}

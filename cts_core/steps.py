"""Millimetres to whole motor steps and back, and the pose error that rounding costs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .geometry import CtsGeometry
from .kinematics import AXIS_NAMES, Movers, Movers3, Pose, forward, jacobian_rows

if TYPE_CHECKING:
    import numpy as np

    from .kinematics import FloatArray, IntArray, Number
else:
    from .lazy_numpy import np


@dataclass(frozen=True)
class StepTargets:
    """Whole-step targets per mover (int for scalar input, int64 arrays otherwise)."""

    dx_steps: int | IntArray
    dyf_steps: int | IntArray
    dym_steps: int | IntArray


@dataclass(frozen=True)
class StepsPerMm:
    dx: float
    dyf: float
    dym: float

    def __post_init__(self) -> None:
        for name in AXIS_NAMES:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"steps_per_mm of {name} must be positive, got {value!r}")


def movers_to_step_rows(movers_mm: FloatArray, scale: StepsPerMm) -> IntArray:
    """Mover positions (..., 3) in mm to the nearest whole steps (..., 3), ties to even."""
    spm = np.array([scale.dx, scale.dyf, scale.dym], dtype=np.float64)
    steps: IntArray = np.rint(np.asarray(movers_mm, dtype=np.float64) * spm).astype(np.int64)
    return steps


def step_rows_to_movers(steps: IntArray | FloatArray, scale: StepsPerMm) -> FloatArray:
    """Whole steps (..., 3) back to mover positions in mm (as Status.steps_mm reads them)."""
    spm = np.array([scale.dx, scale.dyf, scale.dym], dtype=np.float64)
    mm: FloatArray = np.asarray(steps, dtype=np.float64) / spm
    return mm


def mm_to_steps(mm: Number, steps_per_mm: float) -> int | IntArray:
    """The nearest whole step (ties to even, as np.rint and Python's round)."""
    if isinstance(mm, (int, float)):
        return round(mm * steps_per_mm)
    steps = np.rint(np.asarray(mm, dtype=np.float64) * steps_per_mm).astype(np.int64)
    return int(steps) if steps.ndim == 0 else steps


def steps_to_mm(steps: int | IntArray, steps_per_mm: float) -> Number:
    if isinstance(steps, int):  # the runner's path: no array overhead
        return steps / steps_per_mm
    mm = np.asarray(steps, dtype=np.float64) / steps_per_mm
    return float(mm) if mm.ndim == 0 else mm


def to_steps(movers: Movers, scale: StepsPerMm) -> StepTargets:
    return StepTargets(
        dx_steps=mm_to_steps(movers.dx_mm, scale.dx),
        dyf_steps=mm_to_steps(movers.dyf_mm, scale.dyf),
        dym_steps=mm_to_steps(movers.dym_mm, scale.dym),
    )


def movers_to_steps(movers_mm: Movers3, scale: StepsPerMm) -> StepTargets:
    """Whole-step targets for one set of mover positions (dx, dyf, dym in mm)."""
    return StepTargets(
        dx_steps=mm_to_steps(movers_mm[0], scale.dx),
        dyf_steps=mm_to_steps(movers_mm[1], scale.dyf),
        dym_steps=mm_to_steps(movers_mm[2], scale.dym),
    )


def achieved_movers(steps: StepTargets, scale: StepsPerMm) -> tuple[Number, Number, Number]:
    """Where the movers really go: the whole-step targets back in millimetres."""
    return (
        steps_to_mm(steps.dx_steps, scale.dx),
        steps_to_mm(steps.dyf_steps, scale.dyf),
        steps_to_mm(steps.dym_steps, scale.dym),
    )


def achieved_pose(
    steps: StepTargets, scale: StepsPerMm, theta_deg: Number, geometry: CtsGeometry
) -> Pose:
    """The pose the rounded steps actually produce (forward kinematics of the achieved movers)."""
    dx, dyf, dym = achieved_movers(steps, scale)
    return forward(dx, dyf, dym, theta_deg, geometry)


@dataclass(frozen=True)
class Resolution:
    """Worst-case pose error from rounding each mover to its nearest step."""

    x_mm: float
    y_mm: float
    alpha_deg: float


def rounding_bound(
    movers: Movers, scale: StepsPerMm, theta_deg: float, geometry: CtsGeometry
) -> Resolution:
    """First-order worst case over every rounding pattern: sum |J_ij| * half a step.

    Exact to first order (the steps are micrometres, the curvature of the
    chain over such a span is negligible).
    """
    rows = jacobian_rows(movers.dx_mm, movers.dyf_mm, movers.dym_mm, theta_deg, geometry)
    half_step = (0.5 / scale.dx, 0.5 / scale.dyf, 0.5 / scale.dym)
    x, y, alpha = (
        sum(abs(float(entry)) * half for entry, half in zip(row, half_step, strict=True))
        for row in rows
    )
    return Resolution(x_mm=x, y_mm=y, alpha_deg=alpha)

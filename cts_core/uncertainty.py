"""How far a measured pose can be trusted, and the tolerance verdict that says so.

`pose_uncertainty` gives the standard uncertainty of the pose the potentiometers
give (docs/runner.md, "The verdict"), from three components, each per mover and
propagated through the kinematics:

- the noise of the reading: the spread of the samples it is the median of
  (the median of n samples has about sqrt(pi / 2n) times one sample's sigma);
- the nonlinearity the rig file's linearity table leaves (`Linearity.residual_counts`),
  or, where the reading lies outside the table or there is none, the INL not
  corrected (`Linearity.uncorrected_counts`, or the calibration record's);
- the fitted geometry's covariance (the rig file's calibration record), through
  the Jacobian of the pose with respect to the geometry and the movers' zeros.

What the rig file does not measure (its calibration ASSUMED) has no figure: the
uncertainty names it (`assumed`) instead of inventing one, and the runner says
so in its banner and in the log.

`decide` is the decision rule: with the expanded uncertainty U = k u (k = 2,
about 95 %), a point is in tolerance when its error plus U is within the
tolerance, out when its error less U is beyond it, and `undecided` otherwise
(ISO 14253-1's rule: never a guess on either side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from .kinematics import AXIS_NAMES, Movers3
from .record import Calibration as Calibration  # re-exported beside what uses it
from .record import GeometryCovariance as GeometryCovariance
from .record import PerAxis
from .rig import Rig

COVERAGE_K = 2.0  # the expanded uncertainty's coverage factor (about 95 % for a normal error)
_MEDIAN_EFFICIENCY = math.pi / 2.0  # var(median of n) ~ (pi / 2) sigma^2 / n


def assumed_parts(rig: Rig) -> tuple[str, ...]:
    """What the rig file's calibration leaves ASSUMED: "potentiometers", "geometry",
    "origin" (the movers' absolute zero), in that order; () when all is measured."""
    record = rig.calibration
    if record is None:
        return ("potentiometers", "geometry")
    parts = []
    if not record.pots_measured:
        parts.append("potentiometers")
    if record.geometry is None:
        parts.append("geometry")
    elif not record.origin_measured:
        parts.append("origin")
    return tuple(parts)


@dataclass(frozen=True)
class PoseUncertainty:
    """Standard uncertainties of a measured pose (mm, deg), and what they leave out."""

    x_mm: float
    y_mm: float
    alpha_deg: float
    movers_mm: Movers3  # each potentiometer's reading
    # The axes whose reading has no measured linearity correction (outside the table, or
    # no table): their INL is in the uncertainty uncorrected, or (unmeasured) not at all.
    uncorrected: tuple[str, ...] = ()
    assumed: tuple[str, ...] = ()  # assumed_parts(rig): not in the figures
    components: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    @property
    def position_mm(self) -> float:
        """The position's standard uncertainty, sqrt(u_x^2 + u_y^2): every direction of the
        error in the plane at once (the largest its distance can have, to first order)."""
        return math.hypot(self.x_mm, self.y_mm)

    def as_json(self) -> dict[str, object]:
        return {
            "x_mm": self.x_mm,
            "y_mm": self.y_mm,
            "alpha_deg": self.alpha_deg,
            "position_mm": self.position_mm,
            **{f"{a}_mm": v for a, v in zip(AXIS_NAMES, self.movers_mm, strict=True)},
            "k": COVERAGE_K,
            "uncorrected": list(self.uncorrected),
            "assumed": list(self.assumed),
            "components": {
                name: {"x_mm": x, "y_mm": y, "alpha_deg": a}
                for name, (x, y, a) in self.components.items()
            },
        }


def pose_uncertainty(
    rig: Rig,
    movers_mm: Movers3,
    theta_deg: float,
    counts: tuple[float, float, float] | None = None,
    sample_sigma_mm: Movers3 | None = None,
    samples: int = 1,
) -> PoseUncertainty:
    """The standard uncertainty of the pose the potentiometers give at `movers_mm`: the call
    any measured pose makes (a campaign's point, a captive trajectory's step).

    counts: the raw readings (where each lies against its linearity table; None: those of
    `movers_mm`, through each potentiometer's `mm_to_counts`); sample_sigma_mm: one
    sample's spread per mover as observed (the settled samples' standard deviation), else
    the calibration record's noise; samples: how many samples the reading is the median
    of (1: a single sample).
    """
    if counts is None:
        dx, dyf, dym = (a.pot.mm_to_counts(v) for a, v in zip(rig.axes, movers_mm, strict=True))
        counts = (dx, dyf, dym)
    from .calibration import PARAM_NAMES, params_of, pose_jacobian

    record = rig.calibration
    n = max(int(samples), 1)
    noise, linearity, uncorrected = [], [], []
    for i, (name, axis) in enumerate(zip(AXIS_NAMES, rig.axes, strict=True)):
        gain = abs(axis.pot.counts_per_mm)
        sigma_mm = None if sample_sigma_mm is None else sample_sigma_mm[i]
        if sigma_mm is None or not math.isfinite(sigma_mm) or samples < 5:
            known = _axis_value(None if record is None else record.pot_noise_counts, i)
            # Without a measured noise, the ADC's own step: a reading is known to a count.
            sigma_mm = (known if known is not None else 1.0 / math.sqrt(12.0)) / gain
        scale = math.sqrt(_MEDIAN_EFFICIENCY / n) if n > 1 else 1.0
        noise.append(sigma_mm * scale)
        table = axis.pot.linearity
        if table is not None and table.covers(counts[i]):
            linearity.append(table.residual_counts / gain)
            continue
        uncorrected.append(name)
        if table is not None:
            linearity.append(table.uncorrected_counts / gain)
        elif (inl := _axis_value(None if record is None else record.pot_inl_counts, i)) is not None:
            linearity.append(inl / gain)
        else:
            linearity.append(0.0)  # not measured: named in `assumed`
    params = params_of(rig.geometry)
    q = np.array([movers_mm], dtype=np.float64)
    jac = pose_jacobian(params, q, np.array([theta_deg]))[0]  # (3, 10)
    movers_jac = jac[:, 6:9]  # d pose / d mover: a zero offset is a mover's displacement
    parts: dict[str, np.ndarray] = {
        "noise": movers_jac @ np.diag(np.square(noise)) @ movers_jac.T,
        "linearity": movers_jac @ np.diag(np.square(linearity)) @ movers_jac.T,
    }
    if record is not None and record.geometry is not None:
        idx = [PARAM_NAMES.index(p) for p in record.geometry.parameters]
        j = jac[:, idx]
        parts["geometry"] = j @ np.array(record.geometry.covariance) @ j.T
    total = sum(parts.values(), np.zeros((3, 3)))
    u = np.sqrt(np.maximum(np.diag(total), 0.0))
    mover_u = np.sqrt(np.square(noise) + np.square(linearity))
    return PoseUncertainty(
        x_mm=float(u[0]),
        y_mm=float(u[1]),
        alpha_deg=float(u[2]),
        movers_mm=(float(mover_u[0]), float(mover_u[1]), float(mover_u[2])),
        uncorrected=tuple(uncorrected),
        assumed=assumed_parts(rig),
        components={
            name: tuple(float(v) for v in np.sqrt(np.maximum(np.diag(c), 0.0)))  # type: ignore[misc]
            for name, c in parts.items()
        },
    )


def _axis_value(values: PerAxis | None, i: int) -> float | None:
    return None if values is None else values[i]


class Verdict(StrEnum):
    """The tolerance verdict of a measured point (`in_tolerance` in the log: true, false,
    or "undecided")."""

    IN = "in"
    OUT = "out"
    UNDECIDED = "undecided"

    def as_json(self) -> bool | str:
        return {Verdict.IN: True, Verdict.OUT: False}.get(self, "undecided")


def decide(
    error_position_mm: float,
    error_alpha_deg: float,
    uncertainty: PoseUncertainty,
    tolerance_position_mm: float,
    tolerance_alpha_deg: float,
    k: float = COVERAGE_K,
) -> Verdict:
    """In when error + k u is within the tolerance for the position and for alpha; out when
    error - k u is beyond it for either; undecided otherwise."""
    e_p, e_a = abs(error_position_mm), abs(error_alpha_deg)
    u_p, u_a = k * uncertainty.position_mm, k * uncertainty.alpha_deg
    if e_p - u_p > tolerance_position_mm or e_a - u_a > tolerance_alpha_deg:
        return Verdict.OUT
    if e_p + u_p <= tolerance_position_mm and e_a + u_a <= tolerance_alpha_deg:
        return Verdict.IN
    return Verdict.UNDECIDED

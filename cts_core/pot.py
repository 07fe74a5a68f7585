"""A potentiometer's calibration: counts to millimetres, the one conversion (docs/rig-file.md).

`PotCalibration.counts_to_mm` is the only place a reading becomes a position:
the runner, `cts status`, `jog`, `park`, the live line and view, the analysis,
the calibration itself and the simulated firmware's referencing all read a
potentiometer through it (docs/architecture.md, "One fact, one place").

A reading is the straight line `mm = (counts - counts_at_zero) / counts_per_mm`
of the counts corrected for the potentiometer's integral nonlinearity (INL)
where the rig file has a `Linearity` table (`cts calibrate pots` measures it):

    corrected = counts - inl(counts)

with inl interpolated linearly between the table's knots (raw counts, strictly
increasing). Outside the knots, over the part of the stroke no sweep could
reach, the table's end value is held: the reading stays continuous, and
`Linearity.covers` says that the correction is missing there, so the stated
uncertainty (`cts_core.uncertainty`) uses the INL uncorrected.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from functools import cached_property


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Linear interpolation in (xs, ys), xs strictly increasing; the end values held outside."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    k = bisect_right(xs, x)
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


@dataclass(frozen=True)
class Linearity:
    """A potentiometer's INL, measured: raw counts minus the straight line, at knots of raw
    counts (strictly increasing), linear between them.

    `residual_counts` is the standard uncertainty of a corrected reading within the knots
    (what the correction leaves: its knots' noise and the interpolation between them);
    `uncorrected_counts` the one stated outside them, where the INL is not corrected (its
    peak over the part swept).
    """

    counts: tuple[float, ...]
    inl_counts: tuple[float, ...]
    residual_counts: float = 0.0
    uncorrected_counts: float = 0.0

    def __post_init__(self) -> None:
        problem = linearity_problem(
            self.counts, self.inl_counts, self.residual_counts, self.uncorrected_counts
        )
        if problem:
            raise ValueError(problem)

    @cached_property
    def corrected_knots(self) -> tuple[float, ...]:
        """The knots on the straight line: the inverse map's abscissae (monotonic)."""
        return tuple(c - i for c, i in zip(self.counts, self.inl_counts, strict=True))

    @property
    def range_counts(self) -> tuple[float, float]:
        """The raw counts the table covers."""
        return self.counts[0], self.counts[-1]

    def covers(self, counts: float) -> bool:
        """Whether a raw reading lies within the table (the correction is measured there)."""
        return self.counts[0] <= counts <= self.counts[-1]

    def inl_at(self, counts: float) -> float:
        """The INL at a raw reading (counts); the nearest end's outside the table."""
        return _interp(counts, self.counts, self.inl_counts)

    def corrected(self, counts: float) -> float:
        """The raw reading less its INL: on the potentiometer's straight line."""
        return counts - self.inl_at(counts)

    def raw(self, corrected: float) -> float:
        """The raw reading whose correction is `corrected` (the exact inverse)."""
        return corrected + _interp(corrected, self.corrected_knots, self.inl_counts)


def linearity_problem(
    counts: tuple[float, ...] | list[float],
    inl_counts: tuple[float, ...] | list[float],
    residual_counts: float = 0.0,
    uncorrected_counts: float = 0.0,
) -> str:
    """Why a table cannot be used ('' when it can): at least two knots, as many INL values,
    all finite, raw counts strictly increasing and the corrected counts too (monotonic:
    a reading maps to one position and back), uncertainties finite and not negative."""
    if len(counts) < 2:
        return "a linearity table needs at least two knots"
    if len(counts) != len(inl_counts):
        return f"{len(counts)} knots in counts but {len(inl_counts)} inl_counts values"
    values = [*counts, *inl_counts, residual_counts, uncorrected_counts]
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return "every value of a linearity table must be a finite number"
    if residual_counts < 0 or uncorrected_counts < 0:
        return "residual_counts and uncorrected_counts must not be negative"
    for k in range(1, len(counts)):
        if not counts[k] > counts[k - 1]:
            return (
                f"counts must increase strictly: knot {k + 1} ({counts[k]:g}) is not above "
                f"{counts[k - 1]:g}"
            )
        if not counts[k] - inl_counts[k] > counts[k - 1] - inl_counts[k - 1]:
            return (
                f"not monotonic between knots {k} and {k + 1}: the corrected counts "
                f"{counts[k - 1] - inl_counts[k - 1]:g}, {counts[k] - inl_counts[k]:g} do not "
                "increase, so two readings would give one position"
            )
    return ""


@dataclass(frozen=True)
class PotCalibration:
    """A potentiometer: its straight line (counts at zero, counts per mm), its ADC, and the
    correction of its nonlinearity where measured (`linearity`, None: a straight line)."""

    counts_at_zero: float
    counts_per_mm: float
    adc_bits: int
    linearity: Linearity | None = None

    def counts_to_mm(self, counts: float) -> float:
        """The mover's position for a raw reading: THE conversion (module docstring)."""
        corrected = counts if self.linearity is None else self.linearity.corrected(counts)
        return (corrected - self.counts_at_zero) / self.counts_per_mm

    def mm_to_counts(self, mm: float) -> float:
        """The raw reading at a position: the exact inverse of `counts_to_mm`."""
        line = self.counts_at_zero + mm * self.counts_per_mm
        return line if self.linearity is None else self.linearity.raw(line)

    def covers(self, counts: float) -> bool:
        """Whether the nonlinearity is corrected at this reading (False without a table)."""
        return self.linearity is not None and self.linearity.covers(counts)

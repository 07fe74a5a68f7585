"""A potentiometer's calibration: counts to millimetres, the one conversion (docs/rig-file.md).

`PotCalibration.counts_to_mm` is the only place a reading becomes a position:
the runner, `cts status`, `jog`, `park`, the live line and view, the analysis,
the calibration itself and the simulated firmware's referencing all read a
potentiometer through it (docs/architecture.md, "One fact, one place").

A reading is the straight line `mm = (counts - counts_at_zero) / counts_per_mm`
of the counts corrected for the potentiometer's integral nonlinearity (INL)
where the rig file has a `Linearity` table (`cts calibrate pots` measures it):

    corrected = counts - inl(counts)

with inl the natural cubic spline through the table's knots (raw counts,
strictly increasing): a smooth INL between knots a few millimetres apart is
followed to a small fraction of a count, where a straight line between them
would cut its curves by counts. Outside the knots, over the part of the stroke
no sweep could reach, the table's end value is held: the reading stays
continuous, and `Linearity.covers` says that the correction is missing there, so
the stated uncertainty (`cts_core.uncertainty`) uses the INL uncorrected.

The correction is monotonic (checked: the spline's slope stays below 1, so the
corrected counts rise with the raw ones), hence `mm_to_counts` is its exact
inverse (Newton's method on a slope near 1: a few steps to 1e-9 counts).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from functools import cached_property


@dataclass(frozen=True)
class Spline:
    """The natural cubic spline through (xs, ys), xs strictly increasing: on segment k,
    y = a + b t + c t^2 + d t^3 with t = x - xs[k]; the end values held outside."""

    xs: tuple[float, ...]
    coefficients: tuple[tuple[float, float, float, float], ...]  # (a, b, c, d) per segment
    first: float  # the values at the ends, held beyond them
    last: float

    @classmethod
    def through(cls, xs: tuple[float, ...], ys: tuple[float, ...]) -> Spline:
        n = len(xs)
        h = [xs[k + 1] - xs[k] for k in range(n - 1)]
        # Second derivatives m (natural: zero at both ends), by the tridiagonal solve.
        m = [0.0] * n
        if n > 2:
            sub, diag, sup, rhs = [], [], [], []
            for k in range(1, n - 1):
                sub.append(h[k - 1])
                diag.append(2.0 * (h[k - 1] + h[k]))
                sup.append(h[k])
                rhs.append(6.0 * ((ys[k + 1] - ys[k]) / h[k] - (ys[k] - ys[k - 1]) / h[k - 1]))
            for k in range(1, len(diag)):  # forward elimination (Thomas)
                w = sub[k] / diag[k - 1]
                diag[k] -= w * sup[k - 1]
                rhs[k] -= w * rhs[k - 1]
            inner = [0.0] * len(diag)
            inner[-1] = rhs[-1] / diag[-1]
            for k in range(len(diag) - 2, -1, -1):
                inner[k] = (rhs[k] - sup[k] * inner[k + 1]) / diag[k]
            m[1:-1] = inner
        coefficients = tuple(
            (
                ys[k],
                (ys[k + 1] - ys[k]) / h[k] - h[k] * (2.0 * m[k] + m[k + 1]) / 6.0,
                m[k] / 2.0,
                (m[k + 1] - m[k]) / (6.0 * h[k]),
            )
            for k in range(n - 1)
        )
        return cls(tuple(xs), coefficients, ys[0], ys[-1])

    def _segment(self, x: float) -> tuple[float, tuple[float, float, float, float]] | None:
        xs = self.xs
        if x <= xs[0] or x >= xs[-1]:
            return None
        k = bisect_right(xs, x) - 1
        return x - xs[k], self.coefficients[k]

    def __call__(self, x: float) -> float:
        found = self._segment(x)
        if found is None:  # the end values held
            return self.first if x <= self.xs[0] else self.last
        t, (a, b, c, d) = found
        return a + t * (b + t * (c + t * d))

    def slope(self, x: float) -> float:
        found = self._segment(x)
        if found is None:
            return 0.0
        t, (_, b, c, d) = found
        return b + t * (2.0 * c + 3.0 * d * t)

    def max_slope(self) -> float:
        """The largest slope anywhere (each segment's quadratic: its ends and its vertex)."""
        best = -math.inf
        for k, (_, b, c, d) in enumerate(self.coefficients):
            h = self.xs[k + 1] - self.xs[k]
            ts = [0.0, h]
            if d != 0.0 and 0.0 < -c / (3.0 * d) < h:
                ts.append(-c / (3.0 * d))
            best = max(best, *(b + t * (2.0 * c + 3.0 * d * t) for t in ts))
        return best


@dataclass(frozen=True)
class Linearity:
    """A potentiometer's INL, measured: raw counts minus the straight line, at knots of raw
    counts (strictly increasing), the natural cubic spline through them.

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
    def spline(self) -> Spline:
        return Spline.through(self.counts, self.inl_counts)

    @property
    def range_counts(self) -> tuple[float, float]:
        """The raw counts the table covers."""
        return self.counts[0], self.counts[-1]

    def covers(self, counts: float) -> bool:
        """Whether a raw reading lies within the table (the correction is measured there)."""
        return self.counts[0] <= counts <= self.counts[-1]

    def inl_at(self, counts: float) -> float:
        """The INL at a raw reading (counts); the nearest end's outside the table."""
        return self.spline(counts)

    def corrected(self, counts: float) -> float:
        """The raw reading less its INL: on the potentiometer's straight line."""
        return counts - self.inl_at(counts)

    def raw(self, corrected: float) -> float:
        """The raw reading whose correction is `corrected` (the inverse, to 1e-9 counts)."""
        x = corrected + self.spline(corrected)
        for _ in range(20):  # the slope is near 1 (checked below 1): a few steps suffice
            step = (x - self.spline(x) - corrected) / (1.0 - self.spline.slope(x))
            x -= step
            if abs(step) < 1e-9:
                break
        return x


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
    steepest = Spline.through(tuple(counts), tuple(inl_counts)).max_slope()
    if not steepest < 1.0:
        return (
            f"not monotonic: the INL rises {steepest:.3g} counts a count somewhere, so the "
            "corrected counts would fall there and two readings give one position"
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

"""The simulated rig's truth: how the rig really is, where the rig file only assumes.

A `SimTruth` makes the simulator differ from the rig file it is given, so that
`cts calibrate` can be tested against values it is not told:

- each potentiometer's real transfer (`PotTruth`): a gain and an offset error
  relative to the rig file's calibration, an integral nonlinearity and noise;
- each mover's real backlash;
- the real kinematic geometry (every `CtsGeometry` parameter, the sting tip's
  mounting error `theta_offset_deg` included) and each mover's zero offset:
  the carriage at `q` mm (in the simulator's own frame) is really at
  `q + zero_offset` for the kinematics.

The errors are relative to a base rig file (`SimTruth.base`, `rig:` in YAML), the
rig as built: the simulator given a calibrated rig file keeps the base's real
potentiometers and reads them with the calibrated file's calibration, as a real
rig would. Without a base the truth is relative to the file the simulator is
given. Without a truth (`SimParams.truth is None`) the simulator is exactly the rig
file, as before. The truth reads from YAML (`load_truth`) for
`cts calibrate pots --sim-truth FILE` (docs/calibration.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from cts_core.geometry import CtsGeometry
from cts_core.kinematics import Movers3, Pose, forward
from cts_core.rig import AXIS_NAMES, PotCalibration, Rig


@dataclass(frozen=True)
class PotTruth:
    """One potentiometer as it really is, relative to the rig file's calibration.

    counts = counts_at_zero + offset_counts
             + counts_per_mm * (1 + gain_error) * mm
             + inl_fraction * span_counts * shape(u)  (u: -1..1 over the stroke)
             + normal(0, noise_counts)

    shape(u), |shape| <= 1, is the INL's form: with `inl_periods` 0 the cubic
    Legendre polynomial P3(u) = (5 u^3 - 3 u) / 2, a bow over the whole stroke,
    orthogonal to a straight line over the whole stroke (not over a part of
    it); otherwise sin(pi * inl_periods * (u + 1)), a ripple of that many
    periods (a wire-wound track's), which leaks little into a line fitted over
    any long part of the stroke.
    """

    gain_error: float = 0.0  # fractional: 0.01 is 1 % more counts per mm
    offset_counts: float = 0.0
    inl_fraction: float = 0.0  # peak INL as a fraction of the stroke's span in counts
    noise_counts: float | None = None  # None: the ADC's own noise (AdcParams)
    inl_periods: float = 0.0  # 0: a cubic bow; else a ripple of this many periods

    def calibration(self, file: PotCalibration) -> PotCalibration:
        """The straight line the potentiometer really follows (the file's own linearity
        table, if it has one, stays: the errors are relative to the file as it is)."""
        return replace(
            file,
            counts_at_zero=file.counts_at_zero + self.offset_counts,
            counts_per_mm=file.counts_per_mm * (1.0 + self.gain_error),
        )


@dataclass(frozen=True)
class SimTruth:
    """Everything about the simulated rig that may differ from its rig file."""

    pots: tuple[PotTruth, PotTruth, PotTruth] = (PotTruth(), PotTruth(), PotTruth())
    backlash_mm: Movers3 | None = None  # None: the rig file's
    geometry: CtsGeometry | None = None  # None: the rig file's
    zero_offset_mm: Movers3 = (0.0, 0.0, 0.0)
    # The rig file the errors above are relative to (the rig as built, whatever it is
    # calibrated to later). None: the rig file the simulator is given. A truth must not move
    # with the file: after `cts calibrate` the simulator is given the calibrated file, and its
    # potentiometers must still be the ones the calibration measured.
    base: Rig | None = None

    def physical(self, rig: Rig) -> Rig:
        """The rig file the truth is relative to, for a simulator given `rig`."""
        return rig if self.base is None else self.base

    def true_geometry(self, rig: Rig) -> CtsGeometry:
        return self.physical(rig).geometry if self.geometry is None else self.geometry

    def true_backlash_mm(self, rig: Rig) -> Movers3:
        if self.backlash_mm is not None:
            return self.backlash_mm
        dx, dyf, dym = (a.backlash_mm for a in self.physical(rig).axes)
        return (dx, dyf, dym)

    def pose(self, rig: Rig, carriage_mm: Any, theta_deg: Any) -> Pose:
        """Where the model really is with the carriages at `carriage_mm` (..., 3) and the
        nominal sting tip angle theta_deg (the geometry's theta offset applies)."""
        q = np.asarray(carriage_mm, dtype=np.float64)
        z = np.asarray(self.zero_offset_mm)
        return forward(
            q[..., 0] + z[0],
            q[..., 1] + z[1],
            q[..., 2] + z[2],
            np.asarray(theta_deg, dtype=np.float64),
            self.true_geometry(rig),
        )


class PotTransfer:
    """Counts for a carriage position, as the truth's potentiometer gives them (noise-free)."""

    def __init__(self, truth: PotTruth, file: PotCalibration, stroke: tuple[float, float]):
        self.line = truth.calibration(file)
        self.lo, self.hi = stroke
        span_counts = abs(file.counts_per_mm) * (self.hi - self.lo)
        self.inl_peak = truth.inl_fraction * span_counts
        self.periods = truth.inl_periods

    def __call__(self, mm: float) -> float:
        counts = self.line.mm_to_counts(mm)
        if self.inl_peak:
            u = (2.0 * mm - self.lo - self.hi) / (self.hi - self.lo)
            if self.periods:
                counts += self.inl_peak * math.sin(math.pi * self.periods * (u + 1.0))
            else:
                counts += self.inl_peak * (5.0 * u**3 - 3.0 * u) / 2.0
        return counts


def targets_example() -> SimTruth:
    """The truth the tests and docs use: the issue's targets (docs/calibration.md)."""
    pot = PotTruth(
        gain_error=0.01, offset_counts=50.0, inl_fraction=0.0005, noise_counts=2.0, inl_periods=5.5
    )
    return SimTruth(pots=(pot, pot, pot), backlash_mm=(0.03, 0.025, 0.035))


# --- YAML ---------------------------------------------------------------------------------

# Every geometry parameter can be off: the names are the geometry's own fields.
_GEOMETRY_ERRORS = tuple(f.name for f in fields(CtsGeometry))
_POT_KEYS = ("gain_error", "offset_counts", "inl_fraction", "noise_counts", "inl_periods")


def _number(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where}: must be a finite number, got {value!r}")
    return float(value)


def _keys(where: str, doc: object, allowed: tuple[str, ...]) -> dict[str, Any]:
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: must be a mapping")
    unknown = sorted(set(doc) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown} (allowed: {', '.join(allowed)})")
    return doc


def truth_from_doc(doc: object, rig: Rig, base_dir: Path | None = None) -> SimTruth:
    """A truth from its YAML form::

    rig: ttp                  # optional: the rig file the errors are relative to
    pots:                     # per axis, or `all:` for the three
      all: {gain_error: 0.01, offset_counts: 50, inl_fraction: 0.0005, noise_counts: 2}
    backlash_mm: {dx: 0.03, dyf: 0.025, dym: 0.035}
    geometry_error: {support_length_mm: 1.5, theta_offset_deg: 0.2}   # added to the rig's
    zero_offset_mm: {dx: 0.4, dyf: -0.3, dym: 0.2}

    Without `rig:` the errors are relative to `rig`, the rig file the simulator is given;
    name the uncalibrated file there to run the calibrated one on the same truth. A
    relative path is relative to `base_dir` (the truth file's folder).
    """
    top = _keys("truth", doc, ("rig", "pots", "backlash_mm", "geometry_error", "zero_offset_mm"))
    base = None
    if top.get("rig") is not None:
        from schemas.rig import load_rig

        if not isinstance(top["rig"], str):
            raise ValueError("truth.rig: must be a rig name or a rig file's path")
        base = load_rig(top["rig"], base_dir)
        rig = base
    pots_doc = _keys("truth.pots", top.get("pots"), ("all", *AXIS_NAMES))
    pots: list[PotTruth] = []
    for axis in AXIS_NAMES:
        values: dict[str, float] = {}
        for source in ("all", axis):
            entry = _keys(f"truth.pots.{source}", pots_doc.get(source), _POT_KEYS)
            values |= {k: _number(f"truth.pots.{source}.{k}", v) for k, v in entry.items()}
        pots.append(PotTruth(**values))

    def movers(name: str) -> Movers3 | None:
        if top.get(name) is None:
            return None
        entry = _keys(f"truth.{name}", top[name], AXIS_NAMES)
        dx, dyf, dym = (_number(f"truth.{name}.{a}", entry.get(a, 0.0)) for a in AXIS_NAMES)
        return (dx, dyf, dym)

    errors = _keys("truth.geometry_error", top.get("geometry_error"), _GEOMETRY_ERRORS)
    geometry = None
    if errors:
        g = rig.geometry
        geometry = replace(
            g,
            **{
                k: getattr(g, k) + _number(f"truth.geometry_error.{k}", v)
                for k, v in errors.items()
            },
        )
    backlash = movers("backlash_mm")
    if backlash is not None and min(backlash) < 0:
        raise ValueError("truth.backlash_mm: must not be negative")
    return SimTruth(
        pots=(pots[0], pots[1], pots[2]),
        backlash_mm=backlash,
        geometry=geometry,
        zero_offset_mm=movers("zero_offset_mm") or (0.0, 0.0, 0.0),
        base=base,
    )


def load_truth(path: Path, rig: Rig) -> SimTruth:
    """The truth in a YAML file; raises ValueError (or schemas.source.SourceError)."""
    from schemas.files import MAX_YAML_BYTES, read_bounded_text
    from schemas.source import load_yaml

    doc = load_yaml(read_bounded_text(path, MAX_YAML_BYTES), str(path))
    return truth_from_doc(doc.data, rig, path.parent)

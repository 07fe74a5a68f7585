"""The measurements `cts calibrate geometry` fits: a CSV, or the `instrument` step's log.

A CSV has one row per measurement, a header naming at least COLUMNS: the movers
as planned and the pose as the instrument measured it. A campaign log (`.mcap`)
holds the `instrument` step's readings on `/cts/instrument` (docs/log-format.md):
every valid reading counts, with the movers as commanded at its point, moved into
the potentiometers' frame: a session's step counts are referenced on the
potentiometers once, at its start, and that reference is off by the reading's
noise and nonlinearity there (micrometres, the same for the whole session). The
fit's zeros go into the potentiometers' `counts_at_zero`, so the movers it fits
must be the potentiometers', not the step counts': the offset is the median, per
axis and log, of the potentiometers' reading less the commanded movers, over the
readings within that potentiometer's linearity table.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from campaign.errors import InvalidInput
from cts_core.kinematics import AXIS_NAMES, MOVER_FIELDS_MM
from cts_core.rig import Rig

COLUMNS = (*MOVER_FIELDS_MM, "theta_deg", "x_mm", "y_mm", "alpha_deg")
SIGMA = (0.02, 0.02, 0.005)  # the instrument's default noise: x, y (mm), alpha (deg)


@dataclass(frozen=True)
class Measurements:
    movers_mm: np.ndarray  # (N, 3)
    theta_deg: np.ndarray  # (N,)
    pose: np.ndarray  # (N, 3): x_mm, y_mm, alpha_deg


def read_measurements(paths: list[Path], rig: Rig | None = None) -> Measurements:
    """Every measurement of the files given, CSVs and logs alike, in their order; `rig`:
    the rig file the logs were run with, whose potentiometers' tables say where their
    readings hold (module docstring)."""
    parts = [_read_log(p, rig) if p.suffix == ".mcap" else _read_csv(p) for p in paths]
    if not parts:
        raise InvalidInput("no measurements given")
    return Measurements(
        np.concatenate([m.movers_mm for m in parts]),
        np.concatenate([m.theta_deg for m in parts]),
        np.concatenate([m.pose for m in parts]),
    )


def _movers(record: object) -> list[float] | None:
    if not isinstance(record, dict):
        return None
    try:
        values = [float(record[f"{a}_mm"]) for a in AXIS_NAMES]
    except (KeyError, TypeError, ValueError):
        return None
    return values if all(math.isfinite(v) for v in values) else None


def reference_offset(
    commanded: np.ndarray, measured: list[list[float] | None], rig: Rig | None
) -> np.ndarray:
    """Per axis: the median of the potentiometers' reading less the commanded movers over
    the readings within its linearity table (0 for an axis with none, or without `rig`)."""
    offset = np.zeros(3)
    if rig is None:
        return offset
    for i, axis in enumerate(rig.axes):
        pot = axis.pot
        d = [
            m[i] - q[i]
            for q, m in zip(commanded, measured, strict=True)
            if m is not None and pot.covers(pot.mm_to_counts(m[i]))
        ]
        offset[i] = float(np.median(d)) if d else 0.0
    return offset


def _read_log(path: Path, rig: Rig | None) -> Measurements:
    """The valid readings of a log's `instrument` step, the movers in the pots' frame."""
    from campaign.log import INSTRUMENT, LogFormatError, read_log

    try:
        raw = read_log(path, (INSTRUMENT.topic,), lambda name: False)  # the readings only
    except (OSError, LogFormatError) as exc:
        raise InvalidInput(f"{path}: {exc}") from None
    rows, measured = [], []
    for reading in raw.decode(INSTRUMENT.topic):
        pose, movers = reading.get("pose"), _movers(reading.get("movers"))
        if not reading.get("ok") or not isinstance(pose, dict) or movers is None:
            continue
        try:
            values = [*movers, float(reading["theta_deg"])]
            values += [float(pose[k]) for k in ("x_mm", "y_mm", "alpha_deg")]
        except (KeyError, TypeError, ValueError):
            continue
        if all(math.isfinite(v) for v in values):
            rows.append(values)
            measured.append(_movers(reading.get("measured_movers")))
    if not rows:
        raise InvalidInput(
            f"{path}: no instrument readings (a log of `cts run` on a matrix with an "
            "`instrument` step: cts calibrate plan-geometry --instrument ...)"
        )
    a = np.array(rows)
    movers = a[:, :3] + reference_offset(a[:, :3], measured, rig)
    return Measurements(movers, a[:, 3], a[:, 4:])


def _read_csv(path: Path) -> Measurements:
    """The CSV: a header naming at least COLUMNS, one measurement a row."""
    from schemas.files import MAX_YAML_BYTES, FileRefused, read_bounded_text

    try:
        text = read_bounded_text(path, MAX_YAML_BYTES)
    except (FileRefused, OSError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"{path}: {exc}") from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise InvalidInput(f"{path}:1: missing columns {', '.join(missing)}")
    rows = []
    for line, row in enumerate(reader, start=2):
        try:
            values = [float(row[c]) for c in COLUMNS]
        except (TypeError, ValueError):
            raise InvalidInput(f"{path}:{line}: every column must be a number") from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidInput(f"{path}:{line}: every value must be finite")
        rows.append(values)
    if not rows:
        raise InvalidInput(f"{path}: no measurements")
    a = np.array(rows)
    return Measurements(a[:, :3], a[:, 3], a[:, 4:])


def write_measurements(path: Path, m: Measurements) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for q, t, p in zip(m.movers_mm, m.theta_deg, m.pose, strict=True):
            w.writerow([f"{v:.6f}" for v in (*q, t, *p)])

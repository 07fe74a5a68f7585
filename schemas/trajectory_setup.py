"""A run's `trajectory:` expanded into the pure values the loop flies (cts_core.trajectory),
with every problem at the FILE:LINE:COLUMN where it was written."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cts_core.errors import CtsCoreError
from cts_core.trajectory import (
    Balance,
    Channel,
    Damping,
    Ejector,
    Ends,
    Flight,
    Method,
    Model,
    ModelPose,
    Stepper,
    Store,
    flight_at_altitude,
    method_named,
    steps_for,
    tunnel_dynamic_pressure_pa,
)
from cts_core.trajectory.balance import FORCE_UNITS_N, MOMENT_UNITS_NM

from .source import Problem, SourceDoc, join_path
from .trajectory import MAX_TRAJECTORY_EVALUATIONS, BalanceSpec, EjectorSpec, TrajectorySpec
from .trajectory_csv import read_table

PREDICTION_COLUMNS = ("t_s", "x_m", "z_m", "theta_deg")
MAX_PREDICTION_ROWS = 100_000
BAR_PA = 1e5


@dataclass(frozen=True)
class PredictionRow:
    """One state of an offline prediction: full-scale, in the trajectory axes."""

    t_s: float
    x_m: float
    z_m: float
    theta_deg: float
    line: int


@dataclass(frozen=True)
class Trajectory:
    """A run's captive trajectory: what the loop needs, in cts_core's values."""

    model: Model
    carriage: ModelPose
    method: Method
    dt_s: float
    ends: Ends
    balance: Balance
    tunnel_pressure: str  # what the run's pressure_bar is: "static" or "total"
    source: str  # FILE:LINE:COLUMN of the `trajectory:` key
    prediction_file: Path | None = None
    prediction: tuple[PredictionRow, ...] = ()

    @property
    def steps(self) -> int:
        """The most steps the time limit allows."""
        return steps_for(self.ends, self.dt_s)

    @property
    def evaluations(self) -> int:
        """The most rig poses it can take: a derivative each."""
        return self.method.evaluations(self.steps)

    def as_json(self) -> dict[str, object]:
        """What `cts plan --format json` shows of it."""
        flight, store, ends = self.model.flight, self.model.store, self.ends
        return {
            "source": self.source,
            "start": self.carriage.as_json(),
            "scale": self.model.scale,
            "method": self.method.name,
            "order": self.method.order,
            "dt_s": self.dt_s,
            "steps": self.steps,
            "evaluations": self.evaluations,
            "mass_kg": store.mass_kg,
            "flight": {
                "mach": flight.mach,
                "speed_m_s": flight.speed_m_s,
                "dynamic_pressure_pa": flight.dynamic_pressure_pa,
                "flight_path_deg": flight.flight_path_deg,
            },
            "end": {
                "time_s": ends.time_s,
                "distance_m": ends.distance_m,
                "pitch_limit_deg": ends.pitch_limit_deg,
                "margin_mm": ends.margin_mm,
            },
            "tunnel_pressure": self.tunnel_pressure,
            "prediction": None if self.prediction_file is None else str(self.prediction_file),
        }

    def describe(self) -> str:
        """One line for a person: the start, the method, the bounds, the flight."""
        c, f, e = self.carriage, self.model.flight, self.ends
        ends = [f"{e.time_s:g} s"]
        if e.distance_m is not None:
            ends.append(f"{e.distance_m:g} m from the carriage")
        if e.pitch_limit_deg is not None:
            ends.append(f"pitch beyond {e.pitch_limit_deg:g} deg")
        ends.append(f"the envelope or the workspace within {e.margin_mm:g} mm")
        return (
            f"a captive trajectory from x {c.x_mm:g}, y {c.y_mm:g} mm, alpha {c.alpha_deg:g} deg "
            f"(the carriage): {self.method.name} in steps of {self.dt_s:g} s full scale, at most "
            f"{self.steps} steps and {self.evaluations} rig poses; store "
            f"{self.model.store.mass_kg:g} kg at 1:{1 / self.model.scale:g}, Mach {f.mach:g}, "
            f"{f.speed_m_s:.1f} m/s, q {f.dynamic_pressure_pa / 1000:.2f} kPa; it ends at "
            + ", ".join(ends)
        )

    def stepper(self) -> Stepper:
        return Stepper(self.model, self.carriage, self.method, self.dt_s, self.ends)

    def tunnel_q_pa(self, mach: float, pressure_bar: float) -> float:
        """The tunnel's dynamic pressure at this Mach number and pressure."""
        return tunnel_dynamic_pressure_pa(mach, pressure_bar * BAR_PA, self.tunnel_pressure)


def read_prediction(path: Path, shown: str) -> tuple[tuple[PredictionRow, ...], list[Problem]]:
    """An offline prediction CSV (t_s, x_m, z_m, theta_deg), its times increasing."""
    rows, problems = read_table(path, shown, PREDICTION_COLUMNS, MAX_PREDICTION_ROWS, "states")
    found = tuple(PredictionRow(line=line, **values) for line, values in rows)
    for a, b in itertools.pairwise(found):
        if b.t_s <= a.t_s:
            problems.append(
                Problem(
                    shown,
                    b.line,
                    1,
                    f"t_s {b.t_s:g} does not follow {a.t_s:g}: times must increase",
                )
            )
            break
    return found, problems


def _at(doc: SourceDoc, path: tuple[Any, ...], message: str) -> Problem:
    mark = doc.mark_for(path)
    return Problem(doc.file, mark.line, mark.column, f"{join_path(path)}: {message}")


def _ejector(
    spec: EjectorSpec, doc: SourceDoc, path: tuple[Any, ...]
) -> tuple[Ejector, list[Problem]]:
    key = "stroke_m" if spec.against == "stroke" else "t_s"
    problems = []
    at: list[float] = []
    for i, row in enumerate(spec.table):
        value = getattr(row, key)
        here = (*path, "table", i)
        if value is None:
            problems.append(_at(doc, here, f"the ejector is against {spec.against}: give {key}"))
            continue
        if not at and value != 0:
            problems.append(_at(doc, here, f"the table starts at {key} 0, not {value:g}"))
        elif at and value <= at[-1]:
            problems.append(
                _at(doc, here, f"{key} {value:g} does not follow {at[-1]:g}: it must increase")
            )
        at.append(float(value))
    forces = tuple(float(r.force_N) for r in spec.table)
    moments = tuple(float(r.moment_Nm) for r in spec.table)
    if problems:
        return Ejector("time", (0.0,), (0.0,), (0.0,), 1.0), problems
    return Ejector(spec.against, tuple(at), forces, moments, float(spec.stroke_m)), []


def _balance(spec: BalanceSpec) -> Balance:
    n, a, m = spec.normal_force, spec.axial_force, spec.pitching_moment
    return Balance(
        normal=Channel(n.value, FORCE_UNITS_N[n.unit], 1.0 if n.positive == "up" else -1.0),
        axial=Channel(a.value, FORCE_UNITS_N[a.unit], 1.0 if a.positive == "aft" else -1.0),
        moment=Channel(m.value, MOMENT_UNITS_NM[m.unit], 1.0 if m.positive == "nose-up" else -1.0),
    )


def build_trajectory(
    spec: TrajectorySpec,
    mach: float,
    doc: SourceDoc,
    path: tuple[Any, ...],
    prediction: tuple[Path | None, tuple[PredictionRow, ...]] = (None, ()),
) -> tuple[Trajectory | None, list[Problem]]:
    """The trajectory of one expanded run (its Mach number is the flight's), or the
    problems that keep it from being flown."""
    ejector, problems = (
        (None, []) if spec.ejector is None else _ejector(spec.ejector, doc, (*path, "ejector"))
    )
    f = spec.flight
    gamma = float(f.parent_pitch_deg) - float(f.parent_alpha_deg)
    try:
        if f.altitude_m is not None:
            flight = flight_at_altitude(mach, float(f.altitude_m), gamma)
        else:
            assert f.dynamic_pressure_pa is not None and f.speed_m_s is not None
            flight = Flight(mach, float(f.speed_m_s), float(f.dynamic_pressure_pa), gamma)
        s = spec.store
        store = Store(
            mass_kg=float(s.mass_kg),
            pitch_inertia_kg_m2=float(s.pitch_inertia_kg_m2),
            reference_area_m2=float(s.reference_area_m2),
            reference_length_m=float(s.reference_length_m),
            cg_forward_m=float(s.cg_forward_m),
            cg_up_m=float(s.cg_up_m),
        )
        damping = Damping(float(spec.damping.cmq_per_rad), float(spec.damping.cnq_per_rad))
        model = (
            Model(store, flight, float(spec.scale), damping=damping)
            if ejector is None
            else Model(store, flight, float(spec.scale), ejector, damping)
        )
        method = method_named(spec.integration.method)
    except CtsCoreError as exc:
        return None, [*problems, _at(doc, path, str(exc))]
    e = spec.end
    ends = Ends(
        time_s=float(e.time_s),
        distance_m=None if e.distance_m is None else float(e.distance_m),
        pitch_limit_deg=None if e.pitch_limit_deg is None else float(e.pitch_limit_deg),
        margin_mm=float(e.margin_mm),
    )
    dt = float(spec.integration.dt_s)
    evaluations = method.evaluations(steps_for(ends, dt))
    if evaluations > MAX_TRAJECTORY_EVALUATIONS:
        problems.append(
            _at(
                doc,
                (*path, "integration", "dt_s"),
                f"{evaluations:,} rig poses ({method.name}, {ends.time_s:g} s in steps of "
                f"{dt:g} s), more than the limit of {MAX_TRAJECTORY_EVALUATIONS:,}",
            )
        )
    if problems:
        return None, problems
    start = spec.start
    where = doc.mark_for(path, key=True)
    return (
        Trajectory(
            model=model,
            carriage=ModelPose(float(start.x_mm), float(start.y_mm), float(start.alpha_deg)),
            method=method,
            dt_s=dt,
            ends=ends,
            balance=_balance(spec.balance),
            tunnel_pressure=spec.tunnel_pressure,
            source=f"{doc.file}:{where.line}:{where.column}",
            prediction_file=prediction[0],
            prediction=prediction[1],
        ),
        [],
    )

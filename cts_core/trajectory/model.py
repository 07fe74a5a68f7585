"""What the equations of motion need to know: the store, the flight, the ejector, the damping.

Every value is at full scale, in SI units, in the frames of docs/trajectory.md:
the trajectory axes x downstream (with the free stream, aft), z up (towards
the parent), pitch theta nose-up positive; the store's body axes at the
balance centre P_M with xi towards the nose and zeta along the up-normal.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass
from typing import Literal

from ..errors import CtsCoreError
from .atmosphere import G0_M_S2, dynamic_pressure_pa, standard_atmosphere


def _positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise CtsCoreError(f"{owner}: {name} must be a finite number > 0, got {value!r}")


def _finite(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise CtsCoreError(f"{owner}: {name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class Store:
    """The full-scale store: mass, pitch inertia about its centre of gravity, where that
    centre is relative to the balance centre P_M (body axes: `cg_forward_m` towards the
    nose, `cg_up_m` along the up-normal), and its reference area and length."""

    mass_kg: float
    pitch_inertia_kg_m2: float
    reference_area_m2: float
    reference_length_m: float
    cg_forward_m: float = 0.0
    cg_up_m: float = 0.0

    def __post_init__(self) -> None:
        _positive(
            "store",
            mass_kg=self.mass_kg,
            pitch_inertia_kg_m2=self.pitch_inertia_kg_m2,
            reference_area_m2=self.reference_area_m2,
            reference_length_m=self.reference_length_m,
        )
        _finite("store", cg_forward_m=self.cg_forward_m, cg_up_m=self.cg_up_m)


@dataclass(frozen=True)
class Flight:
    """The full-scale flight: Mach number, true air speed and dynamic pressure of the
    parent's steady straight flight, and its flight-path angle (the free stream's
    direction above the horizon: a climb is positive), which fixes gravity in the
    trajectory axes."""

    mach: float
    speed_m_s: float
    dynamic_pressure_pa: float
    flight_path_deg: float = 0.0
    gravity_m_s2: float = G0_M_S2

    def __post_init__(self) -> None:
        _positive(
            "flight",
            mach=self.mach,
            speed_m_s=self.speed_m_s,
            dynamic_pressure_pa=self.dynamic_pressure_pa,
        )
        _finite("flight", flight_path_deg=self.flight_path_deg, gravity_m_s2=self.gravity_m_s2)

    @property
    def density_kg_m3(self) -> float:
        return 2.0 * self.dynamic_pressure_pa / (self.speed_m_s * self.speed_m_s)

    @property
    def gravity_xz_m_s2(self) -> tuple[float, float]:
        """Gravity's acceleration in the trajectory axes (x downstream, z up): the free
        stream comes from the flight direction, gamma above the horizon."""
        gamma = math.radians(self.flight_path_deg)
        return self.gravity_m_s2 * math.sin(gamma), -self.gravity_m_s2 * math.cos(gamma)


def flight_at_altitude(mach: float, altitude_m: float, flight_path_deg: float = 0.0) -> Flight:
    """The flight at `mach` in the standard atmosphere at `altitude_m`."""
    air = standard_atmosphere(altitude_m)
    return Flight(
        mach=mach,
        speed_m_s=mach * air.speed_of_sound_m_s,
        dynamic_pressure_pa=dynamic_pressure_pa(mach, air.pressure_pa),
        flight_path_deg=flight_path_deg,
    )


Abscissa = Literal["stroke", "time"]


@dataclass(frozen=True)
class Ejector:
    """The ejector's force and moment on the store against its stroke or against time.

    The force pushes the store away from the parent, along the parent's down
    direction (-z); the moment is about the store's centre of gravity, nose-up
    positive. Both are interpolated linearly in the table; the ejector acts
    while the stroke (the centre of gravity's drop below its carriage position)
    is within `stroke_m`, and for a time table while t is within the table.
    """

    against: Abscissa
    at: tuple[float, ...]  # stroke_m or t_s, increasing from 0
    force_n: tuple[float, ...]
    moment_nm: tuple[float, ...]
    stroke_m: float

    def __post_init__(self) -> None:
        n = len(self.at)
        if n < 1 or len(self.force_n) != n or len(self.moment_nm) != n:
            raise CtsCoreError("ejector: the table needs one force and one moment per row")
        _finite("ejector", **{f"row {i}": v for i, v in enumerate(self.at)})
        _finite("ejector", **{f"force {i}": v for i, v in enumerate(self.force_n)})
        _finite("ejector", **{f"moment {i}": v for i, v in enumerate(self.moment_nm)})
        if self.at[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(self.at)):
            raise CtsCoreError("ejector: the table must start at 0 and increase row by row")
        _positive("ejector", stroke_m=self.stroke_m)

    def load(self, t_s: float, stroke_m: float) -> tuple[float, float]:
        """(force N, moment N m) at this time and stroke; zero once the store has left."""
        if stroke_m > self.stroke_m:
            return 0.0, 0.0
        x = max(0.0, stroke_m) if self.against == "stroke" else t_s
        if x > self.at[-1]:
            return 0.0, 0.0
        return _interpolate(self.at, self.force_n, x), _interpolate(self.at, self.moment_nm, x)


def _interpolate(xs: tuple[float, ...], ys: tuple[float, ...], x: float) -> float:
    if len(xs) == 1 or x <= xs[0]:
        return ys[0]
    k = min(bisect.bisect_right(xs, x), len(xs) - 1)
    x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


NO_EJECTOR = Ejector("time", (0.0,), (0.0,), (0.0,), 1e-9)


@dataclass(frozen=True)
class Damping:
    """The rate derivatives a quasi-steady measurement cannot see, per radian of the
    reduced pitch rate q_hat = q l / (2 V) (q nose-up positive, l the reference length,
    V the flight speed): C_m gains C_mq q_hat (nose-up positive, so damping is
    negative) and C_N gains C_Nq q_hat (up positive), both about the centre of gravity."""

    cmq_per_rad: float = 0.0
    cnq_per_rad: float = 0.0

    def __post_init__(self) -> None:
        _finite("damping", cmq_per_rad=self.cmq_per_rad, cnq_per_rad=self.cnq_per_rad)


@dataclass(frozen=True)
class Coefficients:
    """The store's aerodynamic coefficients in its body axes at the balance centre P_M:
    normal force up, axial force aft, pitching moment nose-up, on the reference area and
    length. The same at model and full scale (Mach number matched)."""

    cn: float
    ca: float
    cm: float

    def as_json(self) -> dict[str, float]:
        return {"cn": self.cn, "ca": self.ca, "cm": self.cm}


@dataclass(frozen=True)
class Model:
    """Everything the full-scale equations of motion need, and the model's scale (model
    length over full-scale length)."""

    store: Store
    flight: Flight
    scale: float
    ejector: Ejector = NO_EJECTOR
    damping: Damping = Damping()

    def __post_init__(self) -> None:
        _positive("model", scale=self.scale)

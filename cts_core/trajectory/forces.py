"""The full-scale forces on the store, by origin, and the equations of motion.

In the trajectory axes (x downstream, z up; moments about the centre of
gravity, nose-up positive), with n = (-cos theta, sin theta) the nose axis
and e = (sin theta, cos theta) the up-normal:

- aerodynamic: N e - A n from the measured coefficients, q_inf S (C_N, C_A)
  and q_inf S l C_m at the balance centre, moved to the centre of gravity;
- ejector: its table's force along -z and its moment;
- gravity: m g (sin gamma, -cos gamma), no moment;
- damping: q_inf S C_Nq q_hat along e and q_inf S l C_mq q_hat, with
  q_hat = q l / (2 V).

The parent flies straight at constant speed, so the trajectory axes, fixed
to it, are inertial:

    m du/dt = F_x,   m dw/dt = F_z,   I dq/dt = M,
    dx/dt = u,       dz/dt = w,       dtheta/dt = q.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .model import Coefficients, Model
from .state import State, cg_from_balance_m, nose_axis, up_normal

if TYPE_CHECKING:
    from ..kinematics import FloatArray


@dataclass(frozen=True)
class Force:
    """A force in trajectory axes (N) and its moment about the centre of gravity (N m)."""

    fx_n: float
    fz_n: float
    m_nm: float

    def __add__(self, other: Force) -> Force:
        return Force(self.fx_n + other.fx_n, self.fz_n + other.fz_n, self.m_nm + other.m_nm)

    def as_json(self) -> dict[str, float]:
        return {"fx_N": self.fx_n, "fz_N": self.fz_n, "m_Nm": self.m_nm}


@dataclass(frozen=True)
class Forces:
    """The forces on the store by origin."""

    aerodynamic: Force
    ejector: Force
    gravity: Force
    damping: Force

    @property
    def total(self) -> Force:
        return self.aerodynamic + self.ejector + self.gravity + self.damping

    def as_json(self) -> dict[str, dict[str, float]]:
        return {
            "aerodynamic": self.aerodynamic.as_json(),
            "ejector": self.ejector.as_json(),
            "gravity": self.gravity.as_json(),
            "damping": self.damping.as_json(),
            "total": self.total.as_json(),
        }


def _body_force(normal_n: float, axial_n: float, theta_rad: float) -> tuple[float, float]:
    """N along the up-normal and A aft along the body axis, in trajectory axes."""
    nx, nz = nose_axis(theta_rad)
    ex, ez = up_normal(theta_rad)
    return normal_n * ex - axial_n * nx, normal_n * ez - axial_n * nz


def forces(model: Model, state: State, c: Coefficients) -> Forces:
    """Every force on the store in this state, with these measured coefficients."""
    store, flight = model.store, model.flight
    qs = flight.dynamic_pressure_pa * store.reference_area_m2
    theta = state.theta_rad
    fx, fz = _body_force(qs * c.cn, qs * c.ca, theta)
    # The balance's moment is about P_M; about the centre of gravity it gains r x F, with
    # r = P_M - cg, in the nose-up sense: r_z F_x - r_x F_z.
    gx, gz = cg_from_balance_m(store, theta)
    moment = qs * store.reference_length_m * c.cm + (-gz) * fx - (-gx) * fz
    aerodynamic = Force(fx, fz, moment)

    force_n, moment_nm = model.ejector.load(state.t_s, -state.z_m)
    ejector = Force(0.0, -force_n, moment_nm)

    ax, az = flight.gravity_xz_m_s2
    gravity = Force(store.mass_kg * ax, store.mass_kg * az, 0.0)

    q_hat = state.q_rad_s * store.reference_length_m / (2.0 * flight.speed_m_s)
    dx, dz = _body_force(qs * model.damping.cnq_per_rad * q_hat, 0.0, theta)
    damping = Force(dx, dz, qs * store.reference_length_m * model.damping.cmq_per_rad * q_hat)
    return Forces(aerodynamic, ejector, gravity, damping)


def derivative(model: Model, state: State, total: Force) -> FloatArray:
    """d/dt of the state vector (x, z, theta, u, w, q) under the total force."""
    store = model.store
    return np.array(
        [
            state.u_m_s,
            state.w_m_s,
            state.q_rad_s,
            total.fx_n / store.mass_kg,
            total.fz_n / store.mass_kg,
            total.m_nm / store.pitch_inertia_kg_m2,
        ],
        dtype=np.float64,
    )

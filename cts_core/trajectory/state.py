"""The store's pitch-plane state at full scale, and where it puts the model in the rig.

Trajectory axes (docs/trajectory.md): x downstream (aft, with the free
stream), z up (towards the parent), both in metres from the centre of
gravity's carriage position; theta the store's pitch, nose-up positive, from
the free stream's direction (the tunnel's x axis); u, w, q their rates.

The rig's model frame (docs/kinematics.md) has x downstream, y up and alpha
nose-up, so the mapping keeps every sign: x -> x_mm, z -> y_mm (both scaled by
the model scale, about the carriage pose), and alpha is the store's incidence:
its pitch less the angle its own velocity makes with the free stream,

    alpha = theta - atan2(w, V - u),

so that the model at rest in the tunnel sees the flow the moving store sees.
The rig holds the balance centre P_M, not the centre of gravity: P_M is the
centre of gravity less the store's cg offset turned by theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .model import Model, Store

if TYPE_CHECKING:
    from ..kinematics import FloatArray

# The order of the state vector the integrator carries.
STATE_NAMES = ("x_m", "z_m", "theta_rad", "u_m_s", "w_m_s", "q_rad_s")


@dataclass(frozen=True)
class State:
    """The full-scale state at time t_s (seconds of full-scale time from release)."""

    t_s: float
    x_m: float
    z_m: float
    theta_rad: float
    u_m_s: float
    w_m_s: float
    q_rad_s: float

    @classmethod
    def of(cls, t_s: float, y: FloatArray) -> State:
        return cls(float(t_s), *(float(v) for v in y))

    def vector(self) -> FloatArray:
        return np.array(
            [self.x_m, self.z_m, self.theta_rad, self.u_m_s, self.w_m_s, self.q_rad_s],
            dtype=np.float64,
        )

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    @property
    def q_deg_s(self) -> float:
        return math.degrees(self.q_rad_s)

    @property
    def distance_m(self) -> float:
        """How far the centre of gravity is from its carriage position."""
        return math.hypot(self.x_m, self.z_m)

    def as_json(self) -> dict[str, float]:
        return {
            "t_s": self.t_s,
            "x_m": self.x_m,
            "z_m": self.z_m,
            "theta_deg": self.theta_deg,
            "u_m_s": self.u_m_s,
            "w_m_s": self.w_m_s,
            "q_deg_s": self.q_deg_s,
        }


@dataclass(frozen=True)
class ModelPose:
    """A pose of P_M in the rig's model frame (docs/kinematics.md)."""

    x_mm: float
    y_mm: float
    alpha_deg: float

    def as_json(self) -> dict[str, float]:
        return {"x_mm": self.x_mm, "y_mm": self.y_mm, "alpha_deg": self.alpha_deg}


def nose_axis(theta_rad: float) -> tuple[float, float]:
    """The store's body axis towards the nose, in trajectory axes: (-cos, sin)."""
    return -math.cos(theta_rad), math.sin(theta_rad)


def up_normal(theta_rad: float) -> tuple[float, float]:
    """The store's body up-normal (the direction of a positive normal force)."""
    return math.sin(theta_rad), math.cos(theta_rad)


def cg_from_balance_m(store: Store, theta_rad: float) -> tuple[float, float]:
    """The centre of gravity less the balance centre, in trajectory axes."""
    nx, nz = nose_axis(theta_rad)
    ux, uz = up_normal(theta_rad)
    forward, up = store.cg_forward_m, store.cg_up_m
    return forward * nx + up * ux, forward * nz + up * uz


def release_state(carriage: ModelPose) -> State:
    """At release: at the carriage position, at rest relative to the parent, pitched as the
    carriage pose (at rest, the incidence is the pitch)."""
    return State(0.0, 0.0, 0.0, math.radians(carriage.alpha_deg), 0.0, 0.0, 0.0)


def incidence_rad(model: Model, state: State) -> float:
    """The store's incidence: its pitch less the angle of its velocity relative to the air."""
    return state.theta_rad - math.atan2(state.w_m_s, model.flight.speed_m_s - state.u_m_s)


def model_pose(model: Model, carriage: ModelPose, state: State) -> ModelPose:
    """Where the rig puts the model for this state: P_M scaled about the carriage pose,
    at the store's incidence."""
    x0, z0 = cg_from_balance_m(model.store, math.radians(carriage.alpha_deg))
    x1, z1 = cg_from_balance_m(model.store, state.theta_rad)
    mm = 1000.0 * model.scale
    return ModelPose(
        x_mm=carriage.x_mm + mm * (state.x_m - x1 + x0),
        y_mm=carriage.y_mm + mm * (state.z_m - z1 + z0),
        alpha_deg=math.degrees(incidence_rad(model, state)),
    )

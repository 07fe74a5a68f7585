"""Synchronised trapezoidal moves of the three movers.

Every move is a straight line in mover space: all movers follow one shared
progress profile u(t), from 0 to 1, so they start and arrive together and the
pose path between two points is known exactly (the collision checks rely on
that). The profile is a trapezoid (or a triangle for short moves) whose speed
and acceleration limits are the tightest any mover imposes:

    U_max = min_i v_i / |d_i|        A_max = min_i a_i / |d_i|

A mover that does not move imposes no limit. The trapezoid under those two
limits is one formula, `_trapezoid`, which `sync_profile`, `move_time_s`
(many moves, numpy) and `move_time_one_s` (one move, plain Python) share.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

import numpy as np
import numpy.typing as npt

from .kinematics import Movers3

if TYPE_CHECKING:
    from .kinematics import FloatArray, Number

# Below a nanometre a mover counts as still (and its limit as none), which
# also keeps 1/d finite.
STILL_MM = 1e-6

# Progress rates: one float for one move, or an array of them for many.
Rate = TypeVar("Rate", float, "FloatArray")  # a forward reference: FloatArray is the type checker's


@dataclass(frozen=True)
class Profile:
    """Progress u(t) of a synchronised move, in fractions of the move per second."""

    u_speed: float  # peak progress rate reached, 1/s
    u_accel: float  # progress acceleration, 1/s^2
    t_accel_s: float  # duration of each ramp
    t_cruise_s: float  # duration at peak rate

    @property
    def duration_s(self) -> float:
        return 2.0 * self.t_accel_s + self.t_cruise_s

    def progress(self, t_s: Number) -> Number:
        """u(t): 0 before the move, 1 after it, continuous with continuous speed."""
        if isinstance(t_s, (float, int)):  # one time (the simulator's path): no arrays
            if self.duration_s == 0.0:
                return 1.0
            return min(max(self._piece(min(max(float(t_s), 0.0), self.duration_s)), 0.0), 1.0)
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        u = np.ones_like(t) if self.duration_s == 0.0 else np.clip(self._piece(t), 0.0, 1.0)
        return float(u) if u.ndim == 0 else u

    def _piece(self, t: Number) -> Number:
        """The trapezoid's three pieces, ramp up, cruise and ramp down, at t within the move
        (a float, or an array of times)."""
        ta, tc = self.t_accel_s, self.t_cruise_s
        a, v = self.u_accel, self.u_speed
        ramp_up = 0.5 * a * t * t
        cruise = 0.5 * a * ta * ta + v * (t - ta)
        t_left = self.duration_s - t
        ramp_down = 1.0 - 0.5 * a * t_left * t_left
        if isinstance(t, float):
            return ramp_up if t < ta else cruise if t <= ta + tc else ramp_down
        return np.where(t < ta, ramp_up, np.where(t <= ta + tc, cruise, ramp_down))

    def rate(self, t_s: Number) -> Number:
        """du/dt, the progress rate."""
        t = np.asarray(t_s, dtype=np.float64)
        ta, tc, a = self.t_accel_s, self.t_cruise_s, self.u_accel
        r = np.where(t < ta, a * t, np.where(t <= ta + tc, self.u_speed, a * (self.duration_s - t)))
        r = np.where((t < 0) | (t > self.duration_s), 0.0, r)
        return float(r) if r.ndim == 0 else r


def _rates(
    delta_mm: FloatArray, max_speed_mm_s: FloatArray, max_accel_mm_s2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """U_max and A_max of many moves (rows of delta_mm, movers last); inf where nothing moves."""
    d = np.abs(delta_mm)
    moving = d > STILL_MM
    safe_d = np.where(moving, d, 1.0)
    u_speed = np.min(np.where(moving, max_speed_mm_s / safe_d, np.inf), axis=-1)
    u_accel = np.min(np.where(moving, max_accel_mm_s2 / safe_d, np.inf), axis=-1)
    return u_speed, u_accel


def _rates_one(
    delta_mm: Iterable[float], max_speed_mm_s: Iterable[float], max_accel_mm_s2: Iterable[float]
) -> tuple[float, float]:
    """`_rates` of one move in plain Python (no array overhead)."""
    u_speed = u_accel = math.inf
    for d, v, a in zip(delta_mm, max_speed_mm_s, max_accel_mm_s2, strict=True):
        d = abs(float(d))
        if d > STILL_MM:
            u_speed = min(u_speed, float(v) / d)
            u_accel = min(u_accel, float(a) / d)
    return u_speed, u_accel


def _trapezoid(u_speed: Rate, u_accel: Rate) -> tuple[Rate, Rate, Rate]:
    """The one trapezoid formula: peak rate, ramp time and cruise time of a move.

    The move covers u from 0 to 1, ramping up and down at u_accel with a
    cruise at u_speed between. The ramps cover u_speed^2 / u_accel; where
    that is 1 or more the move is a triangle that peaks half way, at
    sqrt(u_accel). Both cases in one:

        peak = min(u_speed, sqrt(u_accel))
        t_accel = peak / u_accel,  t_cruise = 1 / peak - t_accel

    so the move lasts 2 t_accel + t_cruise = 1 / peak + peak / u_accel.
    Takes floats (plain Python: the runner's path) or arrays (many moves).
    """
    if isinstance(u_speed, np.ndarray):
        peak = np.minimum(u_speed, np.sqrt(u_accel))
    else:
        peak = min(u_speed, math.sqrt(u_accel))
    t_accel = peak / u_accel
    return peak, t_accel, 1.0 / peak - t_accel


def sync_profile(
    delta_mm: Sequence[float] | FloatArray,
    max_speed_mm_s: Sequence[float] | FloatArray,
    max_accel_mm_s2: Sequence[float] | FloatArray,
) -> Profile:
    """The shared profile for one move: per-mover distances and limits, shape (3,)."""
    u_speed, u_accel = _rates_one(delta_mm, max_speed_mm_s, max_accel_mm_s2)
    if math.isinf(u_speed):  # nothing moves
        return Profile(u_speed=0.0, u_accel=0.0, t_accel_s=0.0, t_cruise_s=0.0)
    peak, t_accel, t_cruise = _trapezoid(u_speed, u_accel)
    # A triangle's cruise is zero but for rounding: never let it be negative.
    return Profile(u_speed=peak, u_accel=u_accel, t_accel_s=t_accel, t_cruise_s=max(t_cruise, 0.0))


def move_time_s(
    delta_mm: npt.ArrayLike, max_speed_mm_s: npt.ArrayLike, max_accel_mm_s2: npt.ArrayLike
) -> FloatArray:
    """Durations of many synchronised moves at once: delta_mm of shape (N, 3) -> (N,)."""
    u_speed, u_accel = _rates(
        np.asarray(delta_mm, dtype=np.float64),
        np.asarray(max_speed_mm_s, dtype=np.float64),
        np.asarray(max_accel_mm_s2, dtype=np.float64),
    )
    still = np.isinf(u_speed)
    # Where nothing moves the rates are infinite; any finite stand-in keeps the formula quiet.
    _, t_accel, t_cruise = _trapezoid(np.where(still, 1.0, u_speed), np.where(still, 1.0, u_accel))
    return np.where(still, 0.0, 2.0 * t_accel + np.maximum(t_cruise, 0.0))


def move_time_one_s(delta_mm: Movers3, max_speed_mm_s: Movers3, max_accel_mm_s2: Movers3) -> float:
    """`move_time_s` of a single move in plain Python (no array overhead: the runner's path)."""
    u_speed, u_accel = _rates_one(delta_mm, max_speed_mm_s, max_accel_mm_s2)
    if math.isinf(u_speed):  # nothing moves
        return 0.0
    _, t_accel, t_cruise = _trapezoid(u_speed, u_accel)
    return 2.0 * t_accel + max(t_cruise, 0.0)

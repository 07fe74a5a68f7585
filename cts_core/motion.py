"""Synchronised trapezoidal moves of the three movers.

Every move is a straight line in mover space: all movers follow one shared
progress profile u(t), from 0 to 1, so they start and arrive together and the
pose path between two points is known exactly (the collision checks rely on
that). The profile is a trapezoid (or a triangle for short moves) whose speed
and acceleration limits are the tightest any mover imposes:

    U_max = min_i v_i / |d_i|        A_max = min_i a_i / |d_i|

A mover that does not move imposes no limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Below a nanometre a mover counts as still (and its limit as none), which
# also keeps 1/d finite.
_STILL_MM = 1e-6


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

    def progress(self, t_s: float | np.ndarray) -> float | np.ndarray:
        """u(t): 0 before the move, 1 after it, continuous with continuous speed."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        ta, tc = self.t_accel_s, self.t_cruise_s
        a, v = self.u_accel, self.u_speed
        ramp_up = 0.5 * a * t * t
        cruise = 0.5 * a * ta * ta + v * (t - ta)
        t_left = self.duration_s - t
        ramp_down = 1.0 - 0.5 * a * t_left * t_left
        u = np.where(t < ta, ramp_up, np.where(t <= ta + tc, cruise, ramp_down))
        if self.duration_s == 0.0:
            u = np.ones_like(t)
        u = np.clip(u, 0.0, 1.0)
        return float(u) if u.ndim == 0 else u

    def rate(self, t_s: float | np.ndarray) -> float | np.ndarray:
        """du/dt, the progress rate."""
        t = np.asarray(t_s, dtype=np.float64)
        ta, tc, a = self.t_accel_s, self.t_cruise_s, self.u_accel
        r = np.where(t < ta, a * t, np.where(t <= ta + tc, self.u_speed, a * (self.duration_s - t)))
        r = np.where((t < 0) | (t > self.duration_s), 0.0, r)
        return float(r) if r.ndim == 0 else r


def _limits(delta_mm, max_speed_mm_s, max_accel_mm_s2) -> tuple[np.ndarray, np.ndarray]:
    d = np.abs(np.asarray(delta_mm, dtype=np.float64))
    v = np.asarray(max_speed_mm_s, dtype=np.float64)
    a = np.asarray(max_accel_mm_s2, dtype=np.float64)
    moving = d > _STILL_MM
    safe_d = np.where(moving, d, 1.0)
    u_speed = np.min(np.where(moving, v / safe_d, np.inf), axis=-1)
    u_accel = np.min(np.where(moving, a / safe_d, np.inf), axis=-1)
    return u_speed, u_accel


def sync_profile(
    delta_mm: np.ndarray | list[float],
    max_speed_mm_s: np.ndarray | list[float],
    max_accel_mm_s2: np.ndarray | list[float],
) -> Profile:
    """The shared profile for one move: per-mover distances and limits, shape (3,)."""
    u_speed, u_accel = (float(x) for x in _limits(delta_mm, max_speed_mm_s, max_accel_mm_s2))
    if math.isinf(u_speed):  # nothing moves
        return Profile(u_speed=0.0, u_accel=0.0, t_accel_s=0.0, t_cruise_s=0.0)
    if u_speed * u_speed / u_accel >= 1.0:  # triangle: never reaches the speed limit
        t_accel = math.sqrt(1.0 / u_accel)
        return Profile(
            u_speed=u_accel * t_accel, u_accel=u_accel, t_accel_s=t_accel, t_cruise_s=0.0
        )
    t_accel = u_speed / u_accel
    return Profile(
        u_speed=u_speed,
        u_accel=u_accel,
        t_accel_s=t_accel,
        t_cruise_s=1.0 / u_speed - t_accel,
    )


def move_time_s(
    delta_mm: np.ndarray, max_speed_mm_s: np.ndarray, max_accel_mm_s2: np.ndarray
) -> np.ndarray:
    """Durations of many synchronised moves at once: delta_mm of shape (N, 3) -> (N,)."""
    u_speed, u_accel = _limits(delta_mm, max_speed_mm_s, max_accel_mm_s2)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        triangle = 2.0 * np.sqrt(1.0 / u_accel)
        trapezoid = 1.0 / u_speed + u_speed / u_accel
        t = np.where(u_speed * u_speed / u_accel >= 1.0, triangle, trapezoid)
    return np.where(np.isinf(u_speed), 0.0, t)


def move_time_one_s(
    delta_mm: tuple[float, float, float],
    max_speed_mm_s: tuple[float, float, float],
    max_accel_mm_s2: tuple[float, float, float],
) -> float:
    """`move_time_s` of a single move in plain Python (no array overhead: the runner's path)."""
    u_speed = u_accel = math.inf
    for d, v, a in zip(delta_mm, max_speed_mm_s, max_accel_mm_s2, strict=True):
        d = abs(d)
        if d > _STILL_MM:
            u_speed = min(u_speed, v / d)
            u_accel = min(u_accel, a / d)
    if math.isinf(u_speed):
        return 0.0
    if u_speed * u_speed / u_accel >= 1.0:
        return 2.0 * math.sqrt(1.0 / u_accel)
    return 1.0 / u_speed + u_speed / u_accel

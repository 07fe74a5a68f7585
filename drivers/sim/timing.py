"""Progress along a move's straight line as a function of time, and its inverse.

A move follows `cts_core.motion.sync_profile`; a controlled stop continues on
the same line, decelerating at the profile's own progress acceleration, so a
stop never leaves the checked path.
"""

from __future__ import annotations

from dataclasses import dataclass

from cts_core.motion import Profile


@dataclass(frozen=True)
class Timing:
    """u(t) = u0 + progress of `profile` since t0 (or of a stop ramp when `ramp_rate` is set)."""

    t0_s: float
    u0: float
    profile: Profile | None = None
    ramp_rate: float = 0.0  # stop ramp: initial progress rate, 1/s
    ramp_accel: float = 0.0  # stop ramp: deceleration, 1/s^2

    @property
    def duration_s(self) -> float:
        if self.profile is not None:
            return self.profile.duration_s
        return self.ramp_rate / self.ramp_accel if self.ramp_accel > 0 else 0.0

    @property
    def t_end_s(self) -> float:
        return self.t0_s + self.duration_s

    @property
    def u_end(self) -> float:
        return self.u_at(self.t_end_s)

    def u_at(self, t_s: float) -> float:
        dt = min(max(t_s - self.t0_s, 0.0), self.duration_s)
        if self.profile is not None:
            return self.u0 + float(self.profile.progress(dt)) * (1.0 - self.u0)
        return self.u0 + self.ramp_rate * dt - 0.5 * self.ramp_accel * dt * dt

    def rate_at(self, t_s: float) -> float:
        dt = t_s - self.t0_s
        if dt < 0 or dt > self.duration_s:
            return 0.0
        if self.profile is not None:
            return float(self.profile.rate(dt)) * (1.0 - self.u0)
        return self.ramp_rate - self.ramp_accel * dt

    def t_at(self, u: float) -> float | None:
        """The first time progress reaches u, None if it never does (bisection: u is monotonic)."""
        if u > self.u_end + 1e-12:
            return None
        lo, hi = self.t0_s, self.t_end_s
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.u_at(mid) >= u:
                hi = mid
            else:
                lo = mid
        return hi

    def stop_ramp(self, t_s: float) -> Timing:
        """Decelerate from the state at t_s along the same line."""
        accel = self.profile.u_accel * (1.0 - self.u0) if self.profile else self.ramp_accel
        return Timing(t0_s=t_s, u0=self.u_at(t_s), ramp_rate=self.rate_at(t_s), ramp_accel=accel)

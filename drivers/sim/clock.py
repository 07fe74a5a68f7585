"""Clocks for the simulated rig: real time, scaled time, or no waiting at all."""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol

from ..status import TimeBase


class Clock(Protocol):
    """Seconds of rig time; `sleep` waits that many seconds of rig time."""

    @property
    def time_base(self) -> TimeBase:
        """TimeBase("rig", rig seconds per wall second)."""
        ...

    def now_s(self) -> float: ...

    def sleep(self, duration_s: float) -> None: ...


class ScaledClock:
    """Rig time runs `scale` times faster than the wall clock (1.0 is real time)."""

    def __init__(self, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"time scale must be positive, got {scale!r}")
        self.scale = scale
        self._t0 = time.monotonic()

    @property
    def time_base(self) -> TimeBase:
        return TimeBase("rig", self.scale)

    def now_s(self) -> float:
        return (time.monotonic() - self._t0) * self.scale

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s / self.scale)


class VirtualClock:
    """Rig time that only advances when someone sleeps on it: `sim:inf`, moves without waiting."""

    def __init__(self) -> None:
        self._t = 0.0
        self._lock = threading.Lock()

    @property
    def time_base(self) -> TimeBase:
        return TimeBase("rig", math.inf)

    def now_s(self) -> float:
        return self._t

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            with self._lock:
                self._t += duration_s

"""The in-process simulated rig behind `--driver sim`."""

from __future__ import annotations

import math

from cts_core.rig import Rig

from .clock import Clock, ScaledClock, VirtualClock
from .device import IDLE_TIMEOUT_S, DeviceCore
from .link import SimLink
from .model import RigModel, SimParams


def make_clock(time_scale: float) -> Clock:
    """`math.inf` gives a clock that advances only when slept on (moves without waiting)."""
    return VirtualClock() if math.isinf(time_scale) else ScaledClock(time_scale)


def sim_device(
    rig: Rig,
    clock: Clock,
    params: SimParams | None = None,
    heartbeat_timeout_s: float | None = None,
    idle_timeout_s: float | None = IDLE_TIMEOUT_S,
) -> DeviceCore:
    """A simulated controller with its rig model."""
    return DeviceCore(
        RigModel(rig, clock, params),
        heartbeat_timeout_s=heartbeat_timeout_s,
        idle_timeout_s=idle_timeout_s,
    )


def sim_link(rig: Rig, time_scale: float = 1.0, params: SimParams | None = None) -> SimLink:
    """The link of `--driver sim[:SCALE|:inf]`; its device is `link.device`."""
    clock = make_clock(time_scale)
    # One host in the same process, no heartbeat: no idle timeout either (an operator's
    # prompt may keep it silent for minutes).
    return SimLink(sim_device(rig, clock, params, idle_timeout_s=None), clock)

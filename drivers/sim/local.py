"""The in-process simulated rig behind `--driver sim`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

from cts_core.rig import Rig

from ..timeouts import IDLE_TIMEOUT_S, RETRIES
from .clock import Clock, ScaledClock, VirtualClock
from .device import DeviceCore
from .link import SimLink
from .model import RigModel, SimParams


def make_clock(time_scale: float) -> Clock:
    """`math.inf` gives a clock that advances only when slept on (moves without waiting)."""
    return VirtualClock() if math.isinf(time_scale) else ScaledClock(time_scale)


def ideal(params: SimParams) -> SimParams:
    """`params` without any scatter, noise, nonlinearity or drift: every answer of the rig
    is then exactly reproducible (`cts firmware-sim --ideal`)."""
    return replace(
        params,
        adc=replace(params.adc, noise_counts_rms=0.0, spike_probability=0.0),
        positioning_scatter_mm=0.0,
        backlash_variation_mm=0.0,
        pot_inl_fraction=0.0,
        pot_drift_counts_per_h=0.0,
    )


def sim_device(
    rig: Rig,
    clock: Clock,
    params: SimParams | None = None,
    heartbeat_timeout_s: float | None = None,
    idle_timeout_s: float | None = IDLE_TIMEOUT_S,
    wall_s: Callable[[], float] = time.monotonic,
) -> DeviceCore:
    """A simulated controller with its rig model; `wall_s` is the clock of its watchdog and
    idle timeout (a test's own, to step them by hand)."""
    return DeviceCore(
        RigModel(rig, clock, params),
        heartbeat_timeout_s=heartbeat_timeout_s,
        idle_timeout_s=idle_timeout_s,
        wall_s=wall_s,
    )


def sim_link(
    rig: Rig, time_scale: float = 1.0, params: SimParams | None = None, retries: int = RETRIES
) -> SimLink:
    """The link of `--driver sim[:SCALE|:inf]`; its device is `link.device`."""
    clock = make_clock(time_scale)
    # One host in the same process, no heartbeat: no idle timeout either (an operator's
    # prompt may keep it silent for minutes).
    return SimLink(sim_device(rig, clock, params, idle_timeout_s=None), clock, retries=retries)

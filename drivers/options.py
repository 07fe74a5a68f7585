"""The typed options of each backend (`make_driver(spec, rig, options=...)`), as python-can
types its buses' configuration: one class per backend, every field with its default.

Imports nothing heavy: the backends themselves are imported when one is built.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .timeouts import HEARTBEAT_PERIOD_S, POLL_S, REPLY_TIMEOUT_S, RETRIES, WRITE_TIMEOUT_S

if TYPE_CHECKING:
    from .sim.model import SimParams


@dataclass(frozen=True, kw_only=True)
class SimOptions:
    """`sim`, `sim:SCALE`, `sim:inf`: the simulated rig in this process."""

    params: SimParams | None = None  # None: the rig file's rig, powered up at its park
    retries: int = RETRIES
    poll_s: float = POLL_S  # how often an Operation's wait asks STATUS, rig seconds


@dataclass(frozen=True, kw_only=True)
class WiredOptions:
    """What the serial and CAN links share: the host's timings on the wire (wall time)."""

    reply_timeout_s: float = REPLY_TIMEOUT_S
    retries: int = RETRIES
    heartbeat_period_s: float = HEARTBEAT_PERIOD_S
    poll_s: float = POLL_S


@dataclass(frozen=True, kw_only=True)
class SerialOptions(WiredOptions):
    """`serial:PORT`: the serial protocol on a pyserial port or URL."""

    baudrate: int = 115200
    write_timeout_s: float = WRITE_TIMEOUT_S


@dataclass(frozen=True, kw_only=True)
class CanOptions(WiredOptions):
    """`can:INTERFACE:CHANNEL`: the CAN protocol on a python-can bus. `bus` goes to
    `can.Bus` as python-can's own options for the interface (bitrate...); what is not
    given there comes from python-can's configuration file and CAN_* variables."""

    bus: Mapping[str, object] = field(default_factory=dict)


BackendOptions = SimOptions | SerialOptions | CanOptions

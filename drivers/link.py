"""What a backend provides to the host driver: one command in, one reply out, and an e-stop.

A `Link` owns the wire: framing, sequence numbers, CRCs, retries. The host
driver (`drivers.host.HostDriver`) owns everything else, so the serial, CAN
and in-process backends behave identically above this line.
"""

from __future__ import annotations

import time
from typing import Protocol

from .messages import Command, Reply


class ReplyTimeout(Exception):
    """Raised by `Link.transact` when no valid reply came within the timeout and retries.

    `corrupt_frames` counts replies discarded for a bad CRC meanwhile. Internal:
    the host driver turns it into DriverTimeout, CorruptLink or LinkLost.
    """

    def __init__(self, message: str, corrupt_frames: int = 0) -> None:
        self.corrupt_frames = corrupt_frames
        super().__init__(message)


class TransportClosed(Exception):
    """Raised by a Link when the port or bus itself failed (closed, unplugged, I/O error)."""


class Link(Protocol):
    """The wire-specific part of a driver."""

    name: str  # e.g. "serial:/dev/ttyUSB0", for messages
    heartbeat_period_s: float | None  # None: the device does not watch a heartbeat

    def open(self) -> None: ...

    def transact(self, command: Command) -> Reply:
        """Send one command and return its reply; resend on timeout or NAK CRC (bounded).

        Raises ReplyTimeout or TransportClosed.
        """
        ...

    def send_estop(self) -> None:
        """Send the emergency stop now, bypassing any lock held by `transact`; never raises."""
        ...

    def now_s(self) -> float: ...

    def sleep(self, duration_s: float) -> None: ...

    def close(self) -> None: ...


class WallClock:
    """The clock of a link to real hardware (or to a firmware simulator on a port): wall time."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)

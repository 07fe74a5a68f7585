"""The in-process link: the host driver calls the simulated firmware directly (`--driver sim`)."""

from __future__ import annotations

from ..link import ReplyTimeout
from ..messages import Command, Nak, Reply
from ..status import TimeBase
from .clock import Clock
from .device import DeviceCore


class SimLink:
    """No wire, but the same link faults as the wired simulators: drops, corruption, silence."""

    heartbeat_period_s: float | None = None  # no wire, no watchdog: no heartbeat thread

    def __init__(self, device: DeviceCore, clock: Clock, retries: int = 3, name: str = "sim"):
        self.device = device
        self.clock = clock
        self.retries = retries
        self.name = name
        self._seq = 0

    def open(self) -> None:
        pass

    def transact(self, command: Command) -> Reply:
        self._seq = (self._seq + 1) % 256
        faults = self.device.link_faults
        corrupt = 0
        for _ in range(1 + self.retries):
            if faults.link_dead:
                continue
            faults.count_command()
            if faults.link_dead:
                continue
            reply = self.device.handle(self._seq, command)
            if faults.take_drop():
                continue
            if faults.take_corrupt():
                corrupt += 1
                continue
            if reply.nak is Nak.CRC:
                continue
            return reply
        raise ReplyTimeout(f"no reply to {command.op.name} from {self.name}", corrupt)

    def send_estop(self) -> None:
        if not self.device.link_faults.link_dead:
            self.device.estop()

    @property
    def time_base(self) -> TimeBase:
        """The rig's own clock: the simulator's, at its speed-up."""
        return self.clock.time_base

    def now_s(self) -> float:
        return self.clock.now_s()

    def sleep(self, duration_s: float) -> None:
        self.clock.sleep(duration_s)

    def close(self) -> None:
        pass

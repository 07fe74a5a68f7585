"""The in-process link: the host driver calls the simulated firmware directly (`--driver sim`)."""

from __future__ import annotations

import threading

from ..link import ReplyTimeout, resend_allowed, settled_by_status
from ..messages import ACTING, Command, Nak, Op, Reply, SequenceNumbers
from ..status import TimeBase
from .clock import Clock
from .device import DeviceCore


class SimLink:
    """No wire, but the same link faults as the wired simulators (drops, corruption,
    silence) and the same host rules as the wired links: HELLO first, numbering from
    NEXT, a lost reply recovered through STATUS's LAST before any resend."""

    heartbeat_period_s: float | None = None  # no wire, no watchdog: no heartbeat thread

    def __init__(self, device: DeviceCore, clock: Clock, retries: int = 3, name: str = "sim"):
        self.device = device
        self.clock = clock
        self.retries = retries
        self.name = name
        self._numbers = SequenceNumbers()
        self._greeted = False  # a HELLO was answered
        self._estops = 0  # e-stops sent so far (any thread)
        self._estop_lock = threading.Lock()

    def open(self) -> None:
        pass

    def transact(self, command: Command) -> Reply:
        if command.op is not Op.HELLO and not self._greeted:
            # HELLO first, as on every wire: it takes the controller role and NEXT.
            self.transact(Command(Op.HELLO))
        seq = self._numbers.number(command)
        reply = self._exchange(seq, command)
        self._numbers.settle(command, reply)
        if reply.identity is not None:
            self._greeted = True
        return reply

    def _exchange(self, seq: int, command: Command) -> Reply:
        with self._estop_lock:
            estops_before = self._estops
        corrupt = 0
        timed_out = False  # the previous reply was lost, not damaged
        for attempt in range(1 + self.retries):
            if attempt and command.op in ACTING:
                with self._estop_lock:
                    estopped = self._estops != estops_before
                if not resend_allowed(command, estopped):
                    return Reply(nak=Nak.ESTOP)
            if timed_out and command.op in ACTING:
                probe, damaged = self._attempt(seq, Command(Op.STATUS))
                corrupt += damaged
                if probe is not None and probe.status is not None:
                    settled = settled_by_status(seq, command, probe.status)
                    if settled is not None:
                        return settled
            reply, damaged = self._attempt(seq, command)
            corrupt += damaged
            if reply is not None:
                return reply
            timed_out = not damaged
        raise ReplyTimeout(f"no reply to {command.op.name} from {self.name}", corrupt)

    def _attempt(self, seq: int, command: Command) -> tuple[Reply | None, int]:
        """One frame to the device: its reply, or None if lost; and 1 if it was damaged."""
        faults = self.device.link_faults
        if faults.link_dead:
            return None, 0
        faults.count_command()
        if faults.link_dead:
            return None, 0
        reply = self.device.handle(seq, command)
        if faults.take_drop():
            return None, 0
        if faults.take_corrupt():
            return None, 1
        if reply.nak is Nak.CRC:
            return None, 0
        return reply, 0

    def send_estop(self) -> None:
        with self._estop_lock:
            self._estops += 1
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

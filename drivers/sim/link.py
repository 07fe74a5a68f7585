"""The in-process link: the host driver calls the simulated firmware directly (`--driver sim`)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from ..link import RetryingLink
from ..messages import Command, FrameError, Nak, Op, Reply
from ..status import TimeBase
from ..timeouts import RETRIES
from .clock import Clock
from .device import DeviceCore


@dataclass(frozen=True)
class SimReply:
    """One answer of the in-process device: the number and command it answers, and the
    reply; `damaged` when a link fault corrupted it on the way."""

    seq: int
    op: Op
    reply: Reply
    damaged: bool = False


class SimLink(RetryingLink[tuple[int, Command], SimReply]):
    """No wire, but the same link faults as the wired simulators (drops, corruption,
    silence) and the same host rules (`RetryingLink`): HELLO first, numbering, a lost
    reply recovered through STATUS's LAST before any resend. A frame is a call of the
    device: its answer is there at once or never, so nothing waits."""

    def __init__(self, device: DeviceCore, clock: Clock, retries: int = RETRIES, name: str = "sim"):
        # No wire, no watchdog: no heartbeat thread.
        super().__init__(name, reply_timeout_s=0.0, retries=retries, heartbeat_period_s=None)
        self.device = device
        self.clock = clock
        self._answers: deque[SimReply] = deque()
        self._greeted = False  # a HELLO was answered

    def open(self) -> None:
        pass

    def transact(self, command: Command) -> Reply:
        if command.op is not Op.HELLO and not self._greeted:
            # HELLO first, as on every wire: it takes the controller role and NEXT.
            self.transact(Command(Op.HELLO))
        reply = super().transact(command)
        if reply.identity is not None:
            self._greeted = True
        return reply

    # --- the "wire", for RetryingLink ---------------------------------------------------

    def _encode(self, seq: int, command: Command) -> list[tuple[int, Command]]:
        return [(seq, command)]

    def _send(self, frame: tuple[int, Command]) -> None:
        seq, command = frame
        faults = self.device.link_faults
        if faults.link_dead:
            return
        faults.count_command()
        if faults.link_dead or faults.take_lost_command():
            return
        reply = self.device.handle(seq, command)
        if faults.take_drop():
            return
        self._answers.append(SimReply(seq, command.op, reply, damaged=faults.take_corrupt()))

    def _receive(self, deadline: float) -> SimReply | None:
        return self._answers.popleft() if self._answers else None

    def _reply_reader(self, seq: int, command: Command) -> Callable[[SimReply], Reply | None]:
        def read(answer: SimReply) -> Reply | None:
            if answer.damaged:
                raise FrameError("CRC mismatch", Nak.CRC)
            if answer.seq != seq or answer.op is not command.op:
                return None  # a late answer to another exchange
            return answer.reply

        return read

    def _send_estop_frame(self) -> None:
        if not self.device.link_faults.link_dead:
            self.device.estop()

    # --- the rig's clock ------------------------------------------------------------------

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

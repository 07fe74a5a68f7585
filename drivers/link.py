"""What a backend provides to the host driver: one command in, one reply out, and an e-stop.

A `Link` owns the wire: framing, sequence numbers, CRCs, retries. The host
driver (`drivers.host.HostDriver`) owns everything else, so the serial, CAN
and in-process backends behave identically above this line.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Final, Generic, Protocol, TypeVar

from .messages import ACK, ACTING, Command, FrameError, Nak, Op, Reply, SequenceNumbers
from .status import State, Status, TimeBase

HOST_TIME = TimeBase("host", 1.0)
"""The time base of every link that times with the host's wall clock (serial, CAN)."""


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

    @property
    def time_base(self) -> TimeBase:
        """Which clock `now_s` and `sleep` are on (see `drivers.status.TimeBase`)."""
        ...

    def now_s(self) -> float: ...

    def sleep(self, duration_s: float) -> None: ...

    def close(self) -> None: ...


class WallClock:
    """The clock of a link to real hardware (or to a firmware simulator on a port): wall time."""

    time_base: TimeBase = HOST_TIME

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)


TxFrame = TypeVar("TxFrame")
RxFrame = TypeVar("RxFrame")


class Resend:
    """See `RESEND`."""

    def __repr__(self) -> str:
        return "RESEND"


RESEND: Final = Resend()
"""Returned by a reply reader when the device says it received our command damaged."""


class _TimedOut:
    def __repr__(self) -> str:
        return "TIMED_OUT"


_TIMED_OUT: Final = _TimedOut()


_MOTION = (Op.HOME, Op.MOVE)


def resend_allowed(command: Command, estop_sent: bool) -> bool:
    """A MOVE or HOME is never resent once the host sent the e-stop during its exchange."""
    return not (estop_sent and command.op in _MOTION)


def settled_by_status(seq: int, command: Command, status: Status) -> Reply | None:
    """After a lost reply to acting command `seq`: what a STATUS says about it.

    LAST == seq: the device took it (OK). A MOVE or HOME with the device in ESTOP or
    FAULT: its state's NAK, without resending. None: resend the same frame (the device
    answers a duplicate from memory, or takes it fresh if it never arrived).
    """
    if status.last_seq == seq:
        return ACK
    if command.op in _MOTION and status.state is State.ESTOP:
        return Reply(nak=Nak.ESTOP)
    if command.op in _MOTION and status.state is State.FAULT:
        return Reply(nak=Nak.FAULT)
    return None


class RetryingLink(WallClock, Generic[TxFrame, RxFrame]):
    """The retry loop and the e-stop path shared by the wired links (serial, CAN).

    One command is one exchange, numbered by protocol 2's host rules
    (`SequenceNumbers`: HELLO 0, acting commands NEXT and consume it, read-only
    commands carry it). Send the command's frames, then read frames until the
    reply or `reply_timeout_s`. While reading, a frame failing its CRC
    (`FrameError.crc`) or a reader's RESEND (the device got our frame damaged)
    makes the link resend at once, counted in `ReplyTimeout.corrupt_frames`
    for the former; any other invalid frame is ignored, and so is a frame that
    is not the reply (a late answer, a notice). After a timeout, an acting
    command is not resent blindly: STATUS (same number) first, and LAST equal
    to the number means it was taken (`settled_by_status`); a MOVE or HOME is
    never resent once `send_estop` ran during its exchange (`resend_allowed`).
    At most `retries` resends.

    A subclass gives the wire: `_encode`, `_send` (one frame), `_receive`
    (one frame before a deadline, or None), `_reply_reader` (frames of one
    attempt to a Reply, RESEND or None; it must accept only the reply to that
    command, which the probe STATUS shares the number with) and
    `_send_estop_frame`. Frames go out under `_tx_lock`, held for one frame
    only, so `send_estop` never waits for a transaction in progress.
    """

    heartbeat_period_s: float | None

    def __init__(
        self, name: str, reply_timeout_s: float, retries: int, heartbeat_period_s: float | None
    ) -> None:
        WallClock.__init__(self)
        self.name = name
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries
        self.heartbeat_period_s = heartbeat_period_s
        self._tx_lock = threading.Lock()
        self._numbers = SequenceNumbers()
        self._estops = 0  # e-stops sent so far, from any thread (under _tx_lock)

    def transact(self, command: Command) -> Reply:
        seq = self._numbers.number(command)
        reply = self._exchange(seq, command)
        self._numbers.settle(command, reply)
        return reply

    def _exchange(self, seq: int, command: Command) -> Reply:
        """Send `command` as `seq` until a reply; before resending an acting command,
        ask STATUS whether its reply was lost after the device took it."""
        with self._tx_lock:
            estops_before = self._estops
        frames = self._encode(seq, command)
        corrupt = 0
        timed_out = False  # the previous attempt got no reply: it may have been lost
        for attempt in range(1 + self.retries):
            if attempt and command.op in ACTING:
                with self._tx_lock:
                    estop_sent = self._estops != estops_before
                if not resend_allowed(command, estop_sent):
                    return Reply(nak=Nak.ESTOP)
            if timed_out and command.op in ACTING:
                probe = Command(Op.STATUS)
                answer, damaged = self._attempt(seq, probe, self._encode(seq, probe))
                corrupt += damaged
                if isinstance(answer, Reply) and answer.status is not None:
                    settled = settled_by_status(seq, command, answer.status)
                    if settled is not None:
                        return settled
            answer, damaged = self._attempt(seq, command, frames)
            corrupt += damaged
            if isinstance(answer, Reply):
                return answer
            timed_out = answer is _TIMED_OUT
        raise ReplyTimeout(
            f"no valid reply to {command.op.name} from {self.name} "
            f"after {1 + self.retries} attempts",
            corrupt,
        )

    def _attempt(
        self, seq: int, command: Command, frames: Sequence[TxFrame]
    ) -> tuple[Reply | Resend | _TimedOut, int]:
        """Send the frames once and read until the reply. Returns it, RESEND (damaged on
        either side: send again at once) or _TIMED_OUT; and the replies that failed their
        CRC meanwhile."""
        for frame in frames:
            self._send(frame)
        read = self._reply_reader(seq, command)
        deadline = time.monotonic() + self.reply_timeout_s
        while True:
            received = self._receive(deadline)
            if received is None:
                return _TIMED_OUT, 0
            try:
                reply = read(received)
            except FrameError as exc:
                if exc.crc:
                    return RESEND, 1  # our reply was damaged: ask again at once
                continue
            if isinstance(reply, Reply):
                return reply, 0
            if reply is RESEND:
                return RESEND, 0  # the device received our command damaged
            # None: not the reply (a late answer, a notice) or not complete yet

    def send_estop(self) -> None:
        try:
            with self._tx_lock:
                self._estops += 1  # first: a MOVE in flight is never resent after this
                self._send_estop_frame()
        except Exception:  # the e-stop is best effort on a failing port or bus; never raise
            pass

    # --- the wire ----------------------------------------------------------------------

    def _encode(self, seq: int, command: Command) -> Sequence[TxFrame]:
        """The frames carrying `command` with sequence number `seq`."""
        raise NotImplementedError

    def _send(self, frame: TxFrame) -> None:
        """Send one frame, holding `_tx_lock` while writing; raises TransportClosed."""
        raise NotImplementedError

    def _receive(self, deadline: float) -> RxFrame | None:
        """The next received frame, or None once `time.monotonic()` reaches `deadline`."""
        raise NotImplementedError

    def _reply_reader(
        self, seq: int, command: Command
    ) -> Callable[[RxFrame], Reply | Resend | None]:
        """For one attempt: a frame to its Reply, RESEND, or None (not the reply, or not
        complete yet); raises FrameError for an invalid frame."""
        raise NotImplementedError

    def _send_estop_frame(self) -> None:
        """Put the e-stop on the wire now if the port or bus is open (`_tx_lock` is held)."""
        raise NotImplementedError

"""What a backend provides to the host driver: one command in, one reply out, and an e-stop.

A `Link` owns the wire: framing, sequence numbers, CRCs, retries. The host
driver (`drivers.host.HostDriver`) owns everything else, so the serial, CAN
and in-process backends behave identically above this line. The host rules of
protocol 2 are here once (`RetryingLink`), for every backend.
"""

from __future__ import annotations

import enum
import threading
import time
from collections.abc import Callable, Sequence
from typing import Final, Generic, Protocol, TypeVar

from .messages import ACK, ACTING, Command, FrameError, Nak, Op, Reply, SequenceNumbers
from .status import CONTROLLER, State, Status, TimeBase
from .timeouts import HEARTBEAT_PERIOD_S, REPLY_TIMEOUT_S, RETRIES

HOST_TIME = TimeBase("host", 1.0)
"""The time base of every link that times with the host's wall clock (serial, CAN)."""


class ReplyTimeout(Exception):
    """Raised by `Link.transact` when no valid reply came within the timeout and retries.

    `corrupt_frames` counts the attempts that ended damaged meanwhile (a reply failing
    its CRC, or the device saying it received ours damaged). Internal: the host driver
    turns it into DriverTimeout, CorruptLink or LinkLost.
    """

    def __init__(self, message: str, corrupt_frames: int = 0) -> None:
        self.corrupt_frames = corrupt_frames
        super().__init__(message)


class TransportClosed(Exception):
    """Raised by a Link when the port or bus itself failed (closed, unplugged, I/O error)."""


class ProbeResult(enum.Enum):
    """What the one HEARTBEAT after a command's last attempt found (`Link.probe`)."""

    ANSWERED = "answered"  # a valid reply: the link works, one command's replies were lost
    DAMAGED = "damaged"  # a reply failing its CRC, or the device got ours damaged
    SILENT = "silent"  # nothing within the reply timeout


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

    def probe(self) -> ProbeResult:
        """One HEARTBEAT, one attempt, no resend: is the device still there?

        Raises TransportClosed.
        """
        ...

    def send_estop(self) -> None:
        """Send the emergency stop now, bypassing any lock held by `transact`; never raises."""
        ...

    def quiet_for_s(self) -> float:
        """Wall seconds since the link last sent a command frame (the e-stop aside)."""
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

ESTOP_SENT: Final = "ESTOP"
"""What a `WireTap` is given for the e-stop the host sent."""

WireTap = Callable[[str, object], None]
"""Called with ("host", frame) for every frame the link sends (ESTOP_SENT for the
e-stop) and ("device", frame) for every frame it receives, in order: a wire trace."""

_MOTION = (Op.HOME, Op.MOVE)
_HELLO = Command(Op.HELLO)
_STATUS = Command(Op.STATUS)
_HEARTBEAT = Command(Op.HEARTBEAT)


def resend_allowed(command: Command, estop_sent: bool) -> bool:
    """A MOVE or HOME is never resent once the host sent the e-stop during its exchange."""
    return not (estop_sent and command.op in _MOTION)


def settled_by_status(seq: int, command: Command, status: Status) -> Reply | None:
    """After a lost reply to acting command `seq`: what a STATUS says about it.

    LAST == seq: the device took it (OK). A MOVE or HOME with the device in ESTOP or
    FAULT: its state's NAK, without resending (the device refuses it in that state
    anyway; whether it took the number is unknown: the host reads NEXT again). None:
    resend the same frame (the device answers a duplicate from memory, or takes it
    fresh if it never arrived).
    """
    if status.last_seq == seq:
        return ACK
    if command.op in _MOTION and status.state is State.ESTOP:
        return Reply(nak=Nak.ESTOP)
    if command.op in _MOTION and status.state is State.FAULT:
        return Reply(nak=Nak.FAULT)
    return None


class RetryingLink(Generic[TxFrame, RxFrame]):
    """The host rules of protocol 2, shared by every link (serial, CAN, in-process).

    One command is one exchange, numbered by `SequenceNumbers` (acting commands
    NEXT, read-only ones the host's own count). Send the command's frames, then
    read frames until the reply or `reply_timeout_s`. While reading, a frame
    failing its CRC (`FrameError.crc`) or a reader's RESEND (the device got our
    frame damaged) makes the link resend at once; any other invalid frame is
    ignored, and so is a frame that is not the reply (a late answer, a notice).
    After a timeout, an acting command is not resent blindly: STATUS (a
    read-only exchange of its own, one attempt) first, and LAST equal to its
    number means it was taken (`settled_by_status`); a STATUS unanswered or
    damaged settles nothing, and the command is resent (a duplicate is answered
    from memory). A MOVE or HOME is never resent once `send_estop` ran during
    its exchange (`resend_allowed`). At most `retries` resends. An acting
    exchange that ends without the device's own answer to it (settled by an
    ESTOP or FAULT status, or cut by the host's e-stop) leaves the host unsure
    whether the device took its number: the link reads NEXT again with HELLO
    before anything else.

    A subclass gives the wire: `_encode`, `_send` (one frame; `_tx_lock` is
    held), `_receive` (one frame before a deadline, or None), `_reply_reader`
    (frames of one attempt to a Reply, RESEND or None; it must accept only the
    reply to that command and number) and `_send_estop_frame`, and the clock
    (`now_s`, `sleep`, `time_base`). Frames go out under `_tx_lock`, held for
    one frame only, so `send_estop` never waits for a transaction in progress.
    """

    heartbeat_period_s: float | None

    def __init__(
        self,
        name: str,
        reply_timeout_s: float = REPLY_TIMEOUT_S,
        retries: int = RETRIES,
        heartbeat_period_s: float | None = HEARTBEAT_PERIOD_S,
    ) -> None:
        self.name = name
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries
        self.heartbeat_period_s = heartbeat_period_s
        self.taps: list[WireTap] = []  # a wire trace for tests and diagnostics
        self._tx_lock = threading.RLock()  # re-entrant: an e-stop from inside a send
        self._numbers = SequenceNumbers()
        self._estops = 0  # e-stops sent so far, from any thread (under _tx_lock)
        self._last_sent_s = time.monotonic()

    def transact(self, command: Command) -> Reply:
        reply, known = self._exchange(self._numbers.take(command), command)
        if known:
            self._numbers.settle(command, reply)
            return reply
        # Did the device take the number? Only NEXT tells: read it again.
        ident = self._exchange(self._numbers.take(_HELLO), _HELLO)[0]
        self._numbers.settle(_HELLO, ident)
        if ident.identity is not None and ident.identity.role != CONTROLLER:
            return Reply(nak=Nak.CONTROLLER)
        return reply

    def probe(self) -> ProbeResult:
        answer, damaged = self._attempt(self._numbers.take(_HEARTBEAT), _HEARTBEAT)
        if damaged or answer is RESEND:
            return ProbeResult.DAMAGED
        return ProbeResult.ANSWERED if isinstance(answer, Reply) else ProbeResult.SILENT

    def quiet_for_s(self) -> float:
        with self._tx_lock:
            return time.monotonic() - self._last_sent_s

    def _exchange(self, seq: int, command: Command) -> tuple[Reply, bool]:
        """Send `command` as `seq` until a reply; before resending an acting command,
        ask STATUS whether its reply was lost after the device took it. Returns the
        reply and whether the device's numbering is known after it."""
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
                    return Reply(nak=Nak.ESTOP), False
            if timed_out and command.op in ACTING:
                answer, damaged = self._attempt(self._numbers.take(_STATUS), _STATUS)
                corrupt += damaged
                if isinstance(answer, Reply) and answer.status is not None:
                    settled = settled_by_status(seq, command, answer.status)
                    if settled is not None:
                        return settled, settled.ok
            answer, damaged = self._attempt(seq, command, frames)
            corrupt += damaged
            if isinstance(answer, Reply):
                return answer, True
            timed_out = answer is _TIMED_OUT
        raise ReplyTimeout(
            f"no valid reply to {command.op.name} from {self.name} "
            f"after {1 + self.retries} attempts",
            corrupt,
        )

    def _attempt(
        self, seq: int, command: Command, frames: Sequence[TxFrame] | None = None
    ) -> tuple[Reply | Resend | _TimedOut, int]:
        """Send the frames once and read until the reply. Returns it, RESEND (damaged on
        either side: send again at once) or _TIMED_OUT; and 1 if it ended damaged."""
        for frame in self._encode(seq, command) if frames is None else frames:
            self._put(frame)
        read = self._reply_reader(seq, command)
        deadline = time.monotonic() + self.reply_timeout_s
        while True:
            received = self._receive(deadline)
            if received is None:
                return _TIMED_OUT, 0
            for tap in self.taps:
                tap("device", received)
            try:
                reply = read(received)
            except FrameError as exc:
                if exc.crc:
                    return RESEND, 1  # our reply was damaged: ask again at once
                continue
            if isinstance(reply, Reply):
                return reply, 0
            if reply is RESEND:
                return RESEND, 1  # the device received our command damaged
            # None: not the reply (a late answer, a notice) or not complete yet

    def _put(self, frame: TxFrame) -> None:
        with self._tx_lock:
            for tap in self.taps:
                tap("host", frame)
            self._send(frame)
            self._last_sent_s = time.monotonic()

    def send_estop(self) -> None:
        try:
            with self._tx_lock:
                self._estops += 1  # first: a MOVE in flight is never resent after this
                for tap in self.taps:
                    tap("host", ESTOP_SENT)
                self._send_estop_frame()
        except Exception:  # the e-stop is best effort on a failing port or bus; never raise
            pass

    # --- the wire ----------------------------------------------------------------------

    def _encode(self, seq: int, command: Command) -> Sequence[TxFrame]:
        """The frames carrying `command` with sequence number `seq`."""
        raise NotImplementedError

    def _send(self, frame: TxFrame) -> None:
        """Send one frame (`_tx_lock` is held); raises TransportClosed."""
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

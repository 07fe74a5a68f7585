"""Commands and replies independent of the wire; the serial and CAN codecs encode these."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from .status import Identity, Status


class Op(IntEnum):
    """Host commands. The numbers are the CAN opcodes; serial uses the names."""

    HELLO = 1  # handshake: identity and protocol version
    HEARTBEAT = 2  # nothing else to say; keeps the device's watchdog fed
    STATUS = 3  # status report
    HOME = 4  # reference the step counts on the potentiometers
    MOVE = 5  # synchronised move to absolute step targets
    STOP = 6  # controlled stop along the path
    RESET = 7  # clear a fault or e-stop once its cause is gone


# Commands that change the device, numbered by the sequence rule (protocol 2); HELLO,
# HEARTBEAT and STATUS are read-only: answered whatever their number.
ACTING = frozenset((Op.HOME, Op.MOVE, Op.STOP, Op.RESET))


class Nak(IntEnum):
    """Negative acknowledgement codes (wire codes of both protocols)."""

    CRC = 1  # the frame failed its CRC: the host resends it
    SYNTAX = 2  # the frame is not a command
    UNKNOWN = 3  # unknown command
    RANGE = 4  # a target outside the device's stroke limits
    NOT_REFERENCED = 5  # move before home
    BUSY = 6  # moving or referencing: stop first
    FAULT = 7  # in fault: reset first
    ESTOP = 8  # e-stopped: reset first
    SWITCH = 9  # a switch is still tripped (reset, or a move into a tripped switch)
    SEQUENCE = 10  # CAN: second half of a move without its first half
    STALE = 11  # an acting command whose number is neither NEXT nor a duplicate: not executed
    CONTROLLER = 12  # from a connection that is not the controller: never executed


@dataclass(frozen=True)
class Command:
    """One host command; `target` (dx, dyf, dym steps) only for MOVE."""

    op: Op
    target: tuple[int, int, int] | None = None


@dataclass(frozen=True)
class Reply:
    """The device's answer: an ack, a NAK code, an identity (HELLO) or a status (STATUS)."""

    nak: Nak | None = None
    identity: Identity | None = None
    status: Status | None = None

    @property
    def ok(self) -> bool:
        return self.nak is None


ACK = Reply()


class SequenceNumbers:
    """The host's side of the numbering rule: which number each command carries.

    Acting commands carry NEXT (the device's, from HELLO's reply); once an
    exchange ends with a reply other than NAK STALE or NAK CONTROLLER (the
    device accepted it: OK or a refusal of its own), NEXT advances by one, 0xFF
    to 0x00. Read-only commands (HELLO, HEARTBEAT, STATUS), which the device
    answers whatever their number, carry the host's own count of read-only
    exchanges: 0 for the HELLO that opens the session, then one more for each
    (0xFF to 0x00). So no two read-only exchanges within 256 of each other share
    a number, and a late answer to one is never taken for another's.
    """

    def __init__(self) -> None:
        self.next = 1  # NEXT at the device's power-up, until a HELLO says otherwise
        self.read_only = 0  # the number of the next read-only exchange

    def take(self, command: Command) -> int:
        """The number `command`'s exchange carries (a read-only one consumes its number)."""
        if command.op in ACTING:
            return self.next
        seq, self.read_only = self.read_only, (self.read_only + 1) % 256
        return seq

    def settle(self, command: Command, reply: Reply) -> None:
        """The exchange of `command` ended with `reply`: adopt or consume NEXT."""
        if reply.identity is not None:
            self.next = reply.identity.next_seq % 256
        elif command.op in ACTING and reply.nak not in (Nak.STALE, Nak.CONTROLLER):
            self.next = (self.next + 1) % 256


class FrameError(ValueError):
    """A frame (serial line or CAN frame) that is not valid for its protocol.

    Raised by both codecs, never anything else for bad input. `nak` is what a
    device answers to it (serial: SYNTAX, CRC, UNKNOWN; CAN frames are never
    answered), `seq` the sequence number when it could be read, and `crc` is
    True when only the CRC was wrong (the receiver asks again at once).
    """

    def __init__(self, message: str, nak: Nak = Nak.SYNTAX, seq: int | None = None) -> None:
        self.nak = nak
        self.seq = seq
        super().__init__(message)

    @property
    def crc(self) -> bool:
        return self.nak is Nak.CRC

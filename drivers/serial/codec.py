"""Encoding and decoding of the serial line protocol, version 2 (docs/serial-protocol.md).

A frame is one line of printable ASCII: `PAYLOAD*CCCC\n`, CCCC the CRC-16 of
PAYLOAD in upper-case hex. PAYLOAD is `SS VERB [ARGS]`, SS the sequence number
in two hex digits (`--` where the device cannot know it). The e-stop is the
single byte 0x18 anywhere in the stream, outside any line. Every OK and NAK
answering a decoded command names its verb (`05 OK MOVE`), so a late answer
to one command can never be taken for another's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from cts_core.rig import AXIS_NAMES
from cts_core.steps import StepTargets

from ..messages import ACK, Command, FrameError, Nak, Op, Reply
from ..status import CONTROLLER, OBSERVER, Fault, Identity, PotCounts, State, Status, Switches
from .crc import crc16

ESTOP_BYTE = 0x18
MAX_LINE_BYTES = 120  # bytes before the LF; a longer line is stored no further: NAK SYNTAX
MAX_PAYLOAD_BYTES = 110
VERBS = {
    Op.HELLO: "HELLO",
    Op.HEARTBEAT: "HB",
    Op.STATUS: "STATUS",
    Op.HOME: "HOME",
    Op.MOVE: "MOVE",
    Op.STOP: "STOP",
    Op.RESET: "RESET",
}
_OPS = {verb: op for op, verb in VERBS.items()}
_FRAME = re.compile(rb"^([\x20-\x29\x2b-\x7e]{1,110})\*([0-9A-F]{4})$")
_SEQ = re.compile(r"^(?:[0-9A-F]{2}|--)$")
_HEX2 = re.compile(r"^[0-9A-F]{2}$")
_INT = re.compile(r"^[-+]?[0-9]{1,10}$")
_NAME = re.compile(r"^[A-Za-z0-9._-]{1,24}$")
_ROLES = (CONTROLLER, OBSERVER)


def frame(payload: str) -> bytes:
    """PAYLOAD*CRC\\n."""
    raw = payload.encode("ascii")
    return raw + b"*%04X\n" % crc16(raw)


def check_line(line: bytes) -> str:
    """A line (without its LF; one CR before it is dropped) to its payload, checked for
    form and CRC; raises FrameError SYNTAX (not `PAYLOAD*CCCC`) or CRC."""
    if line.endswith(b"\r"):
        line = line[:-1]
    match = _FRAME.match(line)
    if match is None:
        raise FrameError("not a frame", Nak.SYNTAX)
    payload, crc_hex = match.group(1), match.group(2)
    if crc16(payload) != int(crc_hex, 16):
        raise FrameError("CRC mismatch", Nak.CRC)
    return payload.decode("ascii")


def _words(payload: str) -> tuple[int | None, list[str]]:
    """The sequence number (None for `--`) and the words after it."""
    words = payload.split(" ")
    if not _SEQ.match(words[0]):
        raise FrameError("bad sequence number", Nak.SYNTAX)
    seq = None if words[0] == "--" else int(words[0], 16)
    return seq, words[1:]


def _seq_text(seq: int | None) -> str:
    return "--" if seq is None else f"{seq:02X}"


def _int(word: str, seq: int | None) -> int:
    if not _INT.match(word):
        raise FrameError(f"not an integer: {word!r}", Nak.SYNTAX, seq)
    return int(word)


# --- host -> device ---------------------------------------------------------------------


def encode_command(seq: int, command: Command) -> bytes:
    words = [f"{seq:02X}", VERBS[command.op]]
    if command.op is Op.MOVE:
        assert command.target is not None
        words += [str(int(v)) for v in command.target]
    return frame(" ".join(words))


def parse_command(payload: str) -> tuple[int, Command]:
    """A checked payload to a command; raises FrameError SYNTAX or UNKNOWN (with the
    sequence number when it could be read)."""
    seq, words = _words(payload)
    if seq is None:
        raise FrameError("a command needs a sequence number", Nak.SYNTAX)
    if not words or "" in words:
        # No verb, or an empty word: two spaces in a row, a trailing space.
        raise FrameError("words are separated by exactly one space", Nak.SYNTAX, seq)
    if words[0] not in _OPS:
        raise FrameError("unknown command", Nak.UNKNOWN, seq)
    op = _OPS[words[0]]
    args = words[1:]
    if op is Op.MOVE:
        if len(args) != 3:
            raise FrameError("MOVE takes three step targets", Nak.SYNTAX, seq)
        dx, dyf, dym = (_int(a, seq) for a in args)
        return seq, Command(Op.MOVE, (dx, dyf, dym))
    if args:
        raise FrameError(f"{words[0]} takes no arguments", Nak.SYNTAX, seq)
    return seq, Command(op)


def decode_command(line: bytes) -> tuple[int, Command]:
    """Device side: one line to a command; raises FrameError (never anything else)."""
    return parse_command(check_line(line))


# --- device -> host ---------------------------------------------------------------------


def encode_reply(seq: int | None, reply: Reply, op: Op | None = None) -> bytes:
    """The reply line; `op` is the command answered (None only for `-- NAK CRC`,
    `-- NAK SYNTAX` and the NAKs of lines that were not a command)."""
    s = _seq_text(seq)
    verb = "" if op is None else f" {VERBS[op]}"
    if reply.nak is not None:
        return frame(f"{s} NAK {reply.nak.name}{verb}")
    if reply.identity is not None:
        i = reply.identity
        hb_ms = 0 if i.heartbeat_timeout_s is None else round(i.heartbeat_timeout_s * 1000)
        return frame(
            f"{s} ID {i.device} {i.firmware_version} {i.protocol_version} {hb_ms} "
            f"{i.next_seq:02X} {i.role}"
        )
    if reply.status is not None:
        st = reply.status
        t = st.steps
        p = st.pot_counts
        last = "--" if st.last_seq < 0 else f"{st.last_seq:02X}"
        return frame(
            f"{s} ST {st.state.name} {int(t.dx_steps)} {int(t.dyf_steps)} {int(t.dym_steps)} "
            f"{p.dx} {p.dyf} {p.dym} {st.switches.bits:02X} {st.fault.name} "
            f"{st.fault_axis or '-'} {last}"
        )
    return frame(f"{s} OK{verb}")


def encode_estop_notice() -> bytes:
    """Sent by the device after acting on the e-stop byte (informational)."""
    return frame("-- ESTOP")


@dataclass(frozen=True)
class Answer:
    """One decoded reply line: its sequence number (None for `--`), the command it says
    it answers (ID: HELLO, ST: STATUS, `OK VERB`/`NAK CODE VERB`: VERB; None when the
    line names none) and the reply."""

    seq: int | None
    op: Op | None
    reply: Reply

    def answers(self, seq: int, op: Op) -> bool:
        """Is this the answer to command `op` sent as `seq`? A NAK naming no verb (a line
        that was not a command) is taken by whoever waits on its number."""
        if self.seq != seq:
            return False
        return self.op is op or (self.op is None and self.reply.nak is not None)


def decode_answer(line: bytes, time_s: float = 0.0) -> Answer:
    """Host side: one line to an Answer; raises FrameError (never anything else)."""
    seq, words = _words(check_line(line))
    if not words:
        raise FrameError("empty reply", Nak.SYNTAX, seq)
    verb, args = words[0], words[1:]
    named = _OPS.get(args[-1]) if args else None
    if verb == "OK" and len(args) <= 1 and (not args or named is not None):
        return Answer(seq, named, ACK)
    if verb == "NAK" and args and args[0] in Nak.__members__:
        if len(args) == 1 or (len(args) == 2 and named is not None):
            return Answer(seq, named if len(args) == 2 else None, Reply(nak=Nak[args[0]]))
    if verb == "ESTOP" and not args:
        return Answer(seq, None, Reply(nak=Nak.ESTOP))
    if verb == "ID":
        return Answer(seq, Op.HELLO, Reply(identity=_identity(args, seq)))
    if verb == "ST" and len(args) == 11:
        return Answer(seq, Op.STATUS, Reply(status=_status(args, seq, time_s)))
    raise FrameError(f"unknown reply {verb!r}", Nak.SYNTAX, seq)


def decode_reply(line: bytes, time_s: float = 0.0) -> tuple[int | None, Reply]:
    """Host side: one line to (sequence number, reply); raises FrameError."""
    answer = decode_answer(line, time_s)
    return answer.seq, answer.reply


def _identity(args: list[str], seq: int | None) -> Identity:
    # Protocol 1 sent four fields; they are read so the host can say which protocol it is.
    if len(args) not in (4, 6) or not _NAME.match(args[0]) or not _NAME.match(args[1]):
        raise FrameError("bad identity", Nak.SYNTAX, seq)
    proto, hb_ms = _int(args[2], seq), _int(args[3], seq)
    hb = None if hb_ms <= 0 else hb_ms / 1000.0
    if len(args) == 4:
        return Identity(args[0], args[1], proto, hb)
    if not _HEX2.match(args[4]) or args[5] not in _ROLES:
        raise FrameError("bad NEXT or role", Nak.SYNTAX, seq)
    return Identity(args[0], args[1], proto, hb, next_seq=int(args[4], 16), role=args[5])


def _status(args: list[str], seq: int | None, time_s: float) -> Status:
    state, dx, dyf, dym, pdx, pdyf, pdym, bits, fault, axis, last = args
    if state not in State.__members__ or fault not in Fault.__members__:
        raise FrameError("unknown state or fault", Nak.SYNTAX, seq)
    if not _HEX2.match(bits) or not _SEQ.match(last):
        raise FrameError("bad switch byte or sequence", Nak.SYNTAX, seq)
    if axis != "-" and axis not in AXIS_NAMES:
        raise FrameError("bad fault axis", Nak.SYNTAX, seq)
    return Status(
        state=State[state],
        steps=StepTargets(_int(dx, seq), _int(dyf, seq), _int(dym, seq)),
        pot_counts=PotCounts(_int(pdx, seq), _int(pdyf, seq), _int(pdym, seq)),
        switches=Switches.from_bits(int(bits, 16)),
        fault=Fault[fault],
        fault_axis=None if axis == "-" else axis,
        last_seq=-1 if last == "--" else int(last, 16),
        time_s=time_s,
    )

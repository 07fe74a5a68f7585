"""Frames of the CAN protocol, defined in cts.dbc (the single source of truth), via cantools.

Every frame but the e-stop is 8 bytes whose last byte is a CRC-8 over the
identifier (two big-endian bytes) and bytes 0-6: end-to-end protection on top
of CAN's own CRC, against gateways, buggy stacks and misrouted frames.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import can
import cantools

from cts_core.rig import AXIS_NAMES
from cts_core.steps import StepTargets

from ..messages import ACK, Command, FrameError, Nak, Op, Reply
from ..status import Fault, Identity, PotCounts, State, Status, Switches
from ..timeouts import PAIR_TIMEOUT_S
from .crc import crc8

DBC_PATH = Path(__file__).with_name("cts.dbc")


@functools.cache
def dbc() -> cantools.database.can.Database:
    """cts.dbc, parsed the first time a frame is encoded or decoded (never at import)."""
    db = cantools.database.load_file(str(DBC_PATH))
    if not isinstance(db, cantools.database.can.Database):  # load_file also reads CDD files
        raise TypeError(f"{DBC_PATH} is not a CAN database")
    return db


@dataclass(frozen=True)
class FrameLimits:
    """What the frames can carry, read from the DBC's signals (its single source)."""

    steps_min: int  # the signed 24-bit step fields' range
    steps_max: int
    pot_max: int  # the unsigned 16-bit potentiometer fields' top
    heartbeat_unit_ms: int  # Id_HeartbeatTimeout's scale
    heartbeat_max_ms: int  # and its largest value


def _signal(frame: str, signal: str) -> cantools.database.can.Signal:
    return dbc().get_message_by_name(frame).get_signal_by_name(signal)


def _whole(value: float | None, what: str) -> int:
    if value is None:
        raise TypeError(f"cts.dbc gives no {what}")
    return int(value)


@functools.cache
def frame_limits() -> FrameLimits:
    """The limits of the frame format, from cts.dbc."""
    steps, pot = _signal("CTS_MoveA", "MoveA_DX"), _signal("CTS_Pots", "Pot_DX")
    heartbeat = _signal("CTS_Ident", "Id_HeartbeatTimeout")
    return FrameLimits(
        steps_min=_whole(steps.minimum, "MoveA_DX minimum"),
        steps_max=_whole(steps.maximum, "MoveA_DX maximum"),
        pot_max=_whole(pot.maximum, "Pot_DX maximum"),
        heartbeat_unit_ms=_whole(heartbeat.scale, "Id_HeartbeatTimeout scale"),
        heartbeat_max_ms=_whole(heartbeat.maximum, "Id_HeartbeatTimeout maximum"),
    )


@functools.cache
def estop_id() -> int:
    """CTS_EStop's identifier."""
    return int(dbc().get_message_by_name("CTS_EStop").frame_id)


@functools.cache
def reply_ids() -> tuple[int, ...]:
    """The identifiers of every frame the device sends (the host's receive filter)."""
    return tuple(
        dbc().get_message_by_name(n).frame_id
        for n in ("CTS_Ack", "CTS_Status", "CTS_StepsA", "CTS_StepsB", "CTS_Pots", "CTS_Ident")
    )


# St_FaultAxis in cts.dbc: 0 NONE, then the movers in AXIS_NAMES order (1 DX, 2 DYF, 3 DYM).
_AXIS_CODES: dict[str | None, int] = {
    None: 0,
    **{name: code for code, name in enumerate(AXIS_NAMES, start=1)},
}
_AXIS_BY_CODE = {code: name for name, code in _AXIS_CODES.items()}
_STATUS_PARTS = ("CTS_Status", "CTS_StepsA", "CTS_StepsB", "CTS_Pots")
_HOST_FRAMES = ("CTS_Command", "CTS_MoveA", "CTS_MoveB")


def _crc_input(frame_id: int, data: bytes) -> bytes:
    return frame_id.to_bytes(2, "big") + data[:7]


def encode(name: str, signals: dict[str, int]) -> can.Message:
    """One frame by its DBC name; the CRC signal is filled in here."""
    message = dbc().get_message_by_name(name)
    crc_signal = next(s.name for s in message.signals if s.name.endswith("_Crc"))
    data = bytearray(message.encode({**signals, crc_signal: 0}, strict=True))
    data[7] = crc8(_crc_input(message.frame_id, bytes(data)))
    return can.Message(arbitration_id=message.frame_id, data=bytes(data), is_extended_id=False)


def decode(msg: can.Message) -> tuple[str, dict[str, int]]:
    """A received frame as (DBC name, signals); raises FrameError (never anything else)."""
    if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
        raise FrameError("not a standard data frame")
    try:
        message = dbc().get_message_by_frame_id(msg.arbitration_id)
    except KeyError:
        raise FrameError(f"unknown identifier 0x{msg.arbitration_id:03X}") from None
    data = bytes(msg.data)
    if len(data) != message.length or message.length != 8:
        raise FrameError(f"{message.name}: {len(data)} bytes, expected {message.length}")
    if crc8(_crc_input(message.frame_id, data)) != data[7]:
        raise FrameError(f"{message.name}: CRC mismatch", Nak.CRC)
    try:
        signals = message.decode(data, decode_choices=False)
    except Exception as exc:  # cantools raises several types; all mean "not decodable"
        raise FrameError(f"{message.name}: {exc}") from None
    if not isinstance(signals, dict):  # a container message: none in cts.dbc
        raise FrameError(f"{message.name}: not a plain frame")
    values: dict[str, int] = {}
    for name, value in signals.items():
        if not isinstance(value, int | float) or value != int(value):  # no choices: numbers
            raise FrameError(f"{message.name}: {name} is not a whole number")
        values[name] = int(value)
    return message.name, values


def estop_frame() -> can.Message:
    """The e-stop the host sends: standard identifier 0x001, one data byte 0x01."""
    return can.Message(arbitration_id=estop_id(), data=b"\x01", is_extended_id=False)


def is_estop(msg: can.Message) -> bool:
    """Any standard (11-bit) frame with identifier 0x001, data or remote, of any length.

    No CRC and no length check (fail safe: a damaged e-stop still stops). Extended
    (29-bit) frames are not part of the protocol, whatever their identifier, and error
    frames carry no identifier at all.
    """
    return msg.arbitration_id == estop_id() and not msg.is_extended_id and not msg.is_error_frame


# --- host -> device ---------------------------------------------------------------------


def encode_command(seq: int, command: Command) -> list[can.Message]:
    """The frames of one command: one CTS_Command, or CTS_MoveA then CTS_MoveB for a MOVE."""
    if command.op is Op.MOVE:
        assert command.target is not None
        dx, dyf, dym = command.target
        return [
            encode("CTS_MoveA", {"MoveA_Seq": seq, "MoveA_DX": dx, "MoveA_DYF": dyf}),
            encode("CTS_MoveB", {"MoveB_Seq": seq, "MoveB_DYM": dym}),
        ]
    return [encode("CTS_Command", {"Cmd_Seq": seq, "Cmd_Opcode": int(command.op)})]


@dataclass(frozen=True)
class LoneMoveB:
    """A MoveB with no held MoveA of its Seq: a resend of a move's second half, or a pair
    broken on the way. The firmware decides which (the duplicate rule needs the device's
    memory of its last acting command)."""

    seq: int
    dym: int


Assembled = tuple[int, int, Command | Nak | LoneMoveB]
"""(Seq, opcode to echo, what to do: a command, a NAK to answer, or a lone MoveB)."""


class CommandAssembler:
    """Device side: frames to commands (a move is two frames with one Seq).

    Pure: the arrival time of each frame is given (`now_s`, any monotonic clock in
    seconds), so the pair rule is testable without sleeping.
    """

    def __init__(self) -> None:
        self._move_a: tuple[int, int, int, float] | None = None  # seq, dx, dyf, arrival

    def drop_pending(self) -> None:
        """Forget a held MoveA (the e-stop does: no half-move survives it)."""
        self._move_a = None

    def feed(self, msg: can.Message, now_s: float) -> Assembled | None:
        """What the frame asks for, or None (a MoveA now held); raises FrameError."""
        name, s = decode(msg)
        if name not in _HOST_FRAMES:
            raise FrameError(f"{name} is not a host frame")
        held, self._move_a = self._move_a, None  # any command frame drops a held MoveA
        if name == "CTS_Command":
            seq, code = s["Cmd_Seq"], s["Cmd_Opcode"]
            if code not in Op._value2member_map_ or code == Op.MOVE:
                return seq, code, Nak.UNKNOWN  # MOVE travels as MoveA+MoveB only
            return seq, code, Command(Op(code))
        if name == "CTS_MoveA":
            self._move_a = (s["MoveA_Seq"], s["MoveA_DX"], s["MoveA_DYF"], now_s)
            return None
        if name == "CTS_MoveB":
            seq, dym = s["MoveB_Seq"], s["MoveB_DYM"]
            if held is None or held[0] != seq or now_s - held[3] > PAIR_TIMEOUT_S:
                return seq, int(Op.MOVE), LoneMoveB(seq, dym)
            return seq, int(Op.MOVE), Command(Op.MOVE, (held[1], held[2], dym))
        return None  # unreachable: _HOST_FRAMES are the three above


# --- device -> host ---------------------------------------------------------------------


def heartbeat_timeout_ms(timeout_s: float | None) -> int:
    """Id_HeartbeatTimeout in ms (0: no watchdog); ValueError unless it is a whole number of
    the DBC's units (10 ms) up to its top (2550 ms): the device must never announce another
    timeout than its own."""
    if timeout_s is None:
        return 0
    limits = frame_limits()
    unit, top = limits.heartbeat_unit_ms, limits.heartbeat_max_ms
    ms = round(timeout_s * 1000)
    if not (0 < ms <= top) or ms % unit:
        raise ValueError(
            f"a heartbeat timeout of {timeout_s} s cannot be announced on CAN: "
            f"give a multiple of {unit} ms up to {top / 1000:g} s"
        )
    return ms


def encode_reply(seq: int, op: int, reply: Reply) -> list[can.Message]:
    """The frames answering command `seq` (opcode `op`): Ident, the four status frames,
    or one Ack echoing Seq and opcode."""
    if reply.identity is not None:
        i = reply.identity
        major, minor, patch = (int(p) for p in (i.firmware_version.split(".") + ["0"] * 3)[:3])
        hb_ms = heartbeat_timeout_ms(i.heartbeat_timeout_s)
        return [
            encode(
                "CTS_Ident",
                {
                    "Id_Seq": seq,
                    "Id_Protocol": i.protocol_version,
                    "Id_FwMajor": major,
                    "Id_FwMinor": minor,
                    "Id_FwPatch": patch,
                    "Id_HeartbeatTimeout": hb_ms,
                    "Id_Next": i.next_seq,
                },
            )
        ]
    if reply.status is not None:
        st = reply.status
        t, p = st.steps, st.pot_counts
        return [
            encode(
                "CTS_Status",
                {
                    "St_Seq": seq,
                    "St_State": int(st.state),
                    "St_Fault": int(st.fault),
                    "St_Switches": st.switches.bits,
                    "St_FaultAxis": _AXIS_CODES[st.fault_axis],
                    "St_LastSeqValid": int(st.last_seq >= 0),
                    "St_LastSeq": max(st.last_seq, 0),
                },
            ),
            encode(
                "CTS_StepsA",
                {"StA_Seq": seq, "StA_DX": int(t.dx_steps), "StA_DYF": int(t.dyf_steps)},
            ),
            encode("CTS_StepsB", {"StB_Seq": seq, "StB_DYM": int(t.dym_steps)}),
            encode(
                "CTS_Pots", {"Pot_Seq": seq, "Pot_DX": p.dx, "Pot_DYF": p.dyf, "Pot_DYM": p.dym}
            ),
        ]
    result = 0 if reply.nak is None else int(reply.nak)
    return [encode("CTS_Ack", {"Ack_Seq": seq, "Ack_Opcode": int(op), "Ack_Result": result})]


class ReplyAssembler:
    """Host side: collects the frames answering command `seq`; raises FrameError."""

    def __init__(self, seq: int, op: Op, time_s: float = 0.0) -> None:
        self.seq = seq
        self.op = op
        self.time_s = time_s
        self._parts: dict[str, dict[str, int]] = {}

    def feed(self, msg: can.Message) -> Reply | None:
        """The reply once complete, None meanwhile or for another command's frame."""
        name, s = decode(msg)
        seq = next(v for k, v in s.items() if k.endswith("_Seq"))
        if seq != self.seq:
            return None  # a late answer to an earlier command
        if name == "CTS_Ack":
            if s["Ack_Opcode"] != int(self.op):
                # A late Ack with this Seq to another command (acting and read-only
                # commands are numbered apart, so they may share one): never this one's.
                return None
            if s["Ack_Result"] not in (0, *Nak._value2member_map_):
                raise FrameError(f"unknown Ack_Result {s['Ack_Result']}")
            return ACK if s["Ack_Result"] == 0 else Reply(nak=Nak(s["Ack_Result"]))
        if name == "CTS_Ident":
            if self.op is not Op.HELLO:
                return None  # answers a HELLO, not this command
            hb = s["Id_HeartbeatTimeout"]
            version = f"{s['Id_FwMajor']}.{s['Id_FwMinor']}.{s['Id_FwPatch']}"
            identity = Identity(
                "cts-can",
                version,
                s["Id_Protocol"],
                hb / 1000 if hb else None,
                next_seq=s["Id_Next"],
                role="CONTROLLER",  # one bus, one host: CAN has no observers on the wire
            )
            return Reply(identity=identity)
        if name in _STATUS_PARTS:
            if self.op is not Op.STATUS:
                return None  # answers a STATUS, not this command
            self._parts[name] = s
            if len(self._parts) == len(_STATUS_PARTS):
                return Reply(status=self._status())
            return None
        raise FrameError(f"{name} is not a device frame")

    def _status(self) -> Status:
        st, a, b, p = (self._parts[n] for n in _STATUS_PARTS)
        if (
            st["St_State"] not in State._value2member_map_
            or st["St_Fault"] not in Fault._value2member_map_
        ):
            raise FrameError("unknown state or fault code")
        return Status(
            state=State(st["St_State"]),
            steps=StepTargets(a["StA_DX"], a["StA_DYF"], b["StB_DYM"]),
            pot_counts=PotCounts(p["Pot_DX"], p["Pot_DYF"], p["Pot_DYM"]),
            switches=Switches.from_bits(st["St_Switches"]),
            fault=Fault(st["St_Fault"]),
            fault_axis=_AXIS_BY_CODE[st["St_FaultAxis"]],
            last_seq=st["St_LastSeq"] if st["St_LastSeqValid"] else -1,
            time_s=self.time_s,
        )

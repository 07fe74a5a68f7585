"""Frames of the CAN protocol, defined in cts.dbc (the single source of truth), via cantools.

Every frame but the e-stop is 8 bytes whose last byte is a CRC-8 over the
identifier (two big-endian bytes) and bytes 0-6: end-to-end protection on top
of CAN's own CRC, against gateways, buggy stacks and misrouted frames.
"""

from __future__ import annotations

from pathlib import Path

import can
import cantools

from cts_core.rig import AXIS_NAMES
from cts_core.steps import StepTargets

from ..messages import ACK, Command, FrameError, Nak, Op, Reply
from ..status import Fault, Identity, PotCounts, State, Status, Switches
from .crc import crc8

DBC_PATH = Path(__file__).with_name("cts.dbc")


def _load_dbc(path: Path) -> cantools.database.can.Database:
    db = cantools.database.load_file(str(path))
    if not isinstance(db, cantools.database.can.Database):  # load_file also reads CDD files
        raise TypeError(f"{path} is not a CAN database")
    return db


DB = _load_dbc(DBC_PATH)
ESTOP_ID = DB.get_message_by_name("CTS_EStop").frame_id
# St_FaultAxis in cts.dbc: 0 NONE, then the movers in AXIS_NAMES order (1 DX, 2 DYF, 3 DYM).
_AXIS_CODES: dict[str | None, int] = {
    None: 0,
    **{name: code for code, name in enumerate(AXIS_NAMES, start=1)},
}
_AXIS_BY_CODE = {code: name for name, code in _AXIS_CODES.items()}
REPLY_IDS = tuple(
    DB.get_message_by_name(n).frame_id
    for n in ("CTS_Ack", "CTS_Status", "CTS_StepsA", "CTS_StepsB", "CTS_Pots", "CTS_Ident")
)
STEPS_LIMIT = (1 << 23) - 1  # 24-bit signed step fields
POT_LIMIT = (1 << 16) - 1  # 16-bit potentiometer fields
_STATUS_PARTS = ("CTS_Status", "CTS_StepsA", "CTS_StepsB", "CTS_Pots")


def _crc_input(frame_id: int, data: bytes) -> bytes:
    return frame_id.to_bytes(2, "big") + data[:7]


def encode(name: str, signals: dict[str, int]) -> can.Message:
    """One frame by its DBC name; the CRC signal is filled in here."""
    message = DB.get_message_by_name(name)
    crc_signal = next(s.name for s in message.signals if s.name.endswith("_Crc"))
    data = bytearray(message.encode({**signals, crc_signal: 0}, strict=True))
    data[7] = crc8(_crc_input(message.frame_id, bytes(data)))
    return can.Message(arbitration_id=message.frame_id, data=bytes(data), is_extended_id=False)


def decode(msg: can.Message) -> tuple[str, dict[str, int]]:
    """A received frame as (DBC name, signals); raises FrameError (never anything else)."""
    if msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
        raise FrameError("not a standard data frame")
    try:
        message = DB.get_message_by_frame_id(msg.arbitration_id)
    except KeyError:
        raise FrameError(f"unknown identifier 0x{msg.arbitration_id:03X}") from None
    data = bytes(msg.data)
    if len(data) != message.length or message.length != 8:
        raise FrameError(f"{message.name}: {len(data)} bytes, expected {message.length}")
    if crc8(_crc_input(message.frame_id, data)) != data[7]:
        raise FrameError(f"{message.name}: CRC mismatch", Nak.CRC)
    try:
        signals = message.decode(data, decode_choices=False, scaling=False)
    except Exception as exc:  # cantools raises several types; all mean "not decodable"
        raise FrameError(f"{message.name}: {exc}") from None
    if not isinstance(signals, dict):  # a container message: none in cts.dbc
        raise FrameError(f"{message.name}: not a plain frame")
    values: dict[str, int] = {}
    for name, value in signals.items():
        if not isinstance(value, int | float):  # raw values (no scaling, no choices): numbers
            raise FrameError(f"{message.name}: {name} is not a number")
        values[name] = int(value)
    return message.name, values


def estop_frame() -> can.Message:
    return can.Message(arbitration_id=ESTOP_ID, data=b"\x01", is_extended_id=False)


# --- host -> device ---------------------------------------------------------------------


def encode_command(seq: int, command: Command) -> list[can.Message]:
    if command.op is Op.HEARTBEAT:
        return [encode("CTS_Heartbeat", {"Hb_Seq": seq})]
    if command.op is Op.MOVE:
        assert command.target is not None
        dx, dyf, dym = command.target
        return [
            encode("CTS_MoveA", {"MoveA_Seq": seq, "MoveA_DX": dx, "MoveA_DYF": dyf}),
            encode("CTS_MoveB", {"MoveB_Seq": seq, "MoveB_DYM": dym}),
        ]
    return [encode("CTS_Command", {"Cmd_Seq": seq, "Cmd_Opcode": int(command.op)})]


class CommandAssembler:
    """Device side: frames to commands (a move is two frames with one Seq)."""

    def __init__(self) -> None:
        self._move_a: tuple[int, int, int] | None = None  # seq, dx, dyf

    def feed(self, msg: can.Message) -> tuple[int, int, Command | Nak] | None:
        """(seq, opcode, command or NAK to answer), or None; raises FrameError."""
        name, s = decode(msg)
        if name == "CTS_Heartbeat":
            return s["Hb_Seq"], int(Op.HEARTBEAT), Command(Op.HEARTBEAT)
        if name == "CTS_Command":
            seq, code = s["Cmd_Seq"], s["Cmd_Opcode"]
            if code not in Op._value2member_map_ or code == Op.MOVE:
                return seq, code, Nak.UNKNOWN
            return seq, code, Command(Op(code))
        if name == "CTS_MoveA":
            self._move_a = (s["MoveA_Seq"], s["MoveA_DX"], s["MoveA_DYF"])
            return None
        if name == "CTS_MoveB":
            first, self._move_a = self._move_a, None
            seq = s["MoveB_Seq"]
            if first is None or first[0] != seq:
                return seq, int(Op.MOVE), Nak.SEQUENCE
            return seq, int(Op.MOVE), Command(Op.MOVE, (first[1], first[2], s["MoveB_DYM"]))
        raise FrameError(f"{name} is not a host frame")


# --- device -> host ---------------------------------------------------------------------


def encode_reply(seq: int, op: int, reply: Reply) -> list[can.Message]:
    if reply.identity is not None:
        i = reply.identity
        major, minor, patch = (int(p) for p in (i.firmware_version.split(".") + ["0"] * 3)[:3])
        hb_ms = 0 if i.heartbeat_timeout_s is None else round(i.heartbeat_timeout_s * 1000)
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
        name, s = decode(msg)
        seq = next(v for k, v in s.items() if k.endswith("_Seq"))
        if seq != self.seq:
            return None  # a late answer to an earlier command
        if name == "CTS_Ack":
            if s["Ack_Opcode"] != int(self.op) or s["Ack_Result"] not in (
                0,
                *Nak._value2member_map_,
            ):
                raise FrameError("acknowledgement for another command")
            return ACK if s["Ack_Result"] == 0 else Reply(nak=Nak(s["Ack_Result"]))
        if name == "CTS_Ident":
            hb = s["Id_HeartbeatTimeout"]
            version = f"{s['Id_FwMajor']}.{s['Id_FwMinor']}.{s['Id_FwPatch']}"
            identity = Identity("cts-can", version, s["Id_Protocol"], hb / 1000 if hb else None)
            return Reply(identity=identity)
        if name in _STATUS_PARTS:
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

"""docs/can-protocol.md and drivers/can/cts.dbc say the same things: the page's tables
are parsed and compared with the DBC (through cantools), every worked example's CRC
is recomputed and its bytes decoded, and the example session is replayed against the
firmware simulator, frame for frame."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path

import can
import pytest
from firmware_sim_support import PtyCanBus, firmware_sim

from drivers import timeouts
from drivers.can.codec import dbc, decode, frame_limits
from drivers.can.crc import crc8
from drivers.messages import Nak, Op
from drivers.status import SWITCH_NAMES, Fault, State

DB = dbc()

PAGE = Path(__file__).resolve().parents[1] / "docs" / "can-protocol.md"


@dataclass
class Table:
    heading: str  # the nearest heading above it, without the #s
    header: list[str]
    rows: list[dict[str, str]]


def _cells(line: str) -> list[str]:
    return [c.strip().replace("`", "") for c in line.strip().strip("|").split("|")]


def tables(text: str) -> list[Table]:
    """Every markdown table of the page, under its heading (code blocks skipped)."""
    found: list[Table] = []
    heading, block, in_code = "", [], False
    for line in [*text.splitlines(), ""]:
        if line.startswith("```"):
            in_code = not in_code
        if not in_code and line.startswith("|"):
            block.append(line)
            continue
        if block:
            header = _cells(block[0])
            rows = [dict(zip(header, _cells(b), strict=True)) for b in block[2:]]
            found.append(Table(heading, header, rows))
            block = []
        if not in_code and line.startswith("#"):
            heading = line.lstrip("#").strip()
    return found


TEXT = PAGE.read_text(encoding="utf-8")
TABLES = tables(TEXT)


def table(heading: str) -> Table:
    matches = [t for t in TABLES if t.heading.replace("`", "") == heading]
    assert len(matches) == 1, f"one table under '{heading}', found {len(matches)}"
    return matches[0]


def test_frames_table_is_the_dbc():
    rows = table("Frames").rows
    page = {(int(r["id"], 16), r["name"], r["sender"], int(r["length"])) for r in rows}
    dbc = {(m.frame_id, m.name, m.senders[0], m.length) for m in DB.messages}
    assert page == dbc


def _position(start: int, length: int) -> str:
    first, last = start // 8, (start + length - 1) // 8
    if start % 8 == 0 and length % 8 == 0:
        return f"byte {first}" if first == last else f"bytes {first}-{last}"
    bit = start % 8
    return (
        f"byte {first} bit {bit}" if length == 1 else f"byte {first} bits {bit}-{bit + length - 1}"
    )


@pytest.mark.parametrize("message", DB.messages, ids=lambda m: m.name)
def test_every_signal_of_every_frame_is_on_the_page_as_in_the_dbc(message):
    rows = table(f"0x{message.frame_id:03X} {message.name}").rows
    assert [r["signal"] for r in rows] == [s.name for s in message.signals]
    for row, s in zip(rows, message.signals, strict=True):
        assert int(row["start bit"]) == s.start, s.name
        assert int(row["length"]) == s.length, s.name
        assert row["type"] == ("signed" if s.is_signed else "unsigned"), s.name
        assert float(row["scale"]) == s.scale and s.offset == 0, s.name
        assert row["unit"] == (s.unit or "-"), s.name
        low, high = (int(v) for v in row["range"].split(".."))
        assert (low, high) == (s.minimum, s.maximum), s.name
        # The range is what the bits hold (raw × scale), so no value is out of reach.
        bits = (1 << s.length) - 1
        raw = (-(bits + 1) // 2, bits // 2) if s.is_signed else (0, bits)
        assert (low, high) == (raw[0] * s.scale, raw[1] * s.scale), s.name
        assert row["position"] == _position(s.start, s.length), s.name
        assert s.byte_order == "little_endian", s.name


def _value_tables() -> dict[str, dict[int, str]]:
    """Signal name -> {value: name}, from every table whose heading names signals."""
    out: dict[str, dict[int, str]] = {}
    for t in TABLES:
        if t.header[:2] != ["value", "name"]:
            continue
        for signal in re.findall(r"`(\w+)`", t.heading):
            out[signal] = {int(r["value"]): r["name"] for r in t.rows}
    return out


def test_every_value_table_of_the_dbc_is_on_the_page():
    page = _value_tables()
    dbc = {
        s.name: {int(v): str(n) for v, n in s.choices.items()}
        for m in DB.messages
        for s in m.signals
        if s.choices
    }
    assert page == dbc


def test_the_code_tables_are_the_drivers_enums():
    page = _value_tables()
    assert page["Cmd_Opcode"] == {op.value: op.name for op in Op}
    assert {v: n for v, n in page["Ack_Result"].items() if v} == {n.value: n.name for n in Nak}
    assert page["St_State"] == {s.value: s.name for s in State}
    assert page["St_Fault"] == {f.value: f.name for f in Fault}


def test_switch_bits_are_the_drivers_and_the_dbc_comment():
    rows = table("St_Switches bits").rows
    assert [(int(r["bit"]), r["switch"]) for r in rows] == list(enumerate(SWITCH_NAMES))
    comment = DB.get_message_by_name("CTS_Status").get_signal_by_name("St_Switches").comment
    bits = ", ".join(f"{i} {name}" for i, name in enumerate(SWITCH_NAMES))
    assert comment == f"bit {bits}; 1 is tripped"


def _example_frame(row: dict[str, str]) -> can.Message:
    return can.Message(
        arbitration_id=int(row["id"], 16),
        data=bytes.fromhex(row["data"]),
        is_extended_id=False,
    )


EXAMPLES = table("Worked examples").rows


def test_every_frame_type_has_a_worked_example():
    assert {r["frame"] for r in EXAMPLES} == {m.name for m in DB.messages}


@pytest.mark.parametrize("row", EXAMPLES, ids=lambda r: f"{r['frame']}-{r['data']}")
def test_worked_example_crc_and_values(row):
    frame = _example_frame(row)
    message = DB.get_message_by_frame_id(frame.arbitration_id)
    assert message.name == row["frame"]
    values = {k: int(v) for k, v in (p.split("=") for p in row["signals"].split(", "))}
    if message.name == "CTS_EStop":
        assert values == message.decode(bytes(frame.data))
        return
    data = bytes(frame.data)
    assert crc8(frame.arbitration_id.to_bytes(2, "big") + data[:7]) == data[7]
    _, decoded = decode(frame)
    crc_name = next(s.name for s in message.signals if s.name.endswith("_Crc"))
    assert {k: v for k, v in decoded.items() if k != crc_name} == values


def test_the_crc_section_s_own_example():
    hello = next(r for r in EXAMPLES if r["signals"] == "Cmd_Seq=0, Cmd_Opcode=1")
    crc = bytes.fromhex(hello["data"])[7]
    assert f"its CRC-8 is 0x{crc:02X}" in TEXT
    assert f"`101#{hello['data'].replace(' ', '')}`" in TEXT
    assert crc8(b"123456789") == 0x4B and "give **0x4B**" in TEXT


_LINE = re.compile(
    r"^\((\d+\.\d+)\)\s+vcan0\s+([0-9A-F]{3})\s+\[(\d)\]\s+((?:[0-9A-F]{2} )*[0-9A-F]{2})"
    r"\s+; (host|device): .+$"
)


def _session() -> list[tuple[float, can.Message, str]]:
    block = TEXT.split("## An example session", 1)[1].split("```", 2)[1]
    out = []
    for line in block.strip().splitlines():
        m = _LINE.match(line)
        assert m, f"not a session line: {line!r}"
        data = bytes.fromhex(m[4])
        assert int(m[3]) == len(data), line
        frame = can.Message(arbitration_id=int(m[2], 16), data=data, is_extended_id=False)
        out.append((float(m[1]), frame, m[5]))
    return out


def test_example_session_frames_are_valid():
    for _, frame, who in _session():
        if frame.arbitration_id == 0x001:
            assert who == "host"
            continue
        name, _ = decode(frame)  # length and CRC
        assert DB.get_message_by_name(name).senders == ["HOST" if who == "host" else "CTS"]


def test_example_session_is_what_cts_firmware_sim_answers():
    """The page's session, host frame by host frame, each at least its time after the
    previous one was answered, against `cts firmware-sim --can serial:PTY --ideal` in its own process;
    the device's frames must be exactly the page's."""
    assert "`cts firmware-sim --can socketcan:vcan0 --ideal`" in TEXT
    session = _session()
    steps: list[tuple[float, can.Message, int]] = []  # a host frame, and device frames after it
    for t, frame, who in session:
        if who == "host":
            steps.append((t, frame, 0))
        else:
            t0, f0, n = steps[-1]
            steps[-1] = (t0, f0, n + 1)
    bus = PtyCanBus()
    answered: list[tuple[int, bytes]] = []
    try:
        with firmware_sim("--can", f"serial:{bus.path}", "--ideal"):
            previous_t, answered_at = 0.0, time.monotonic()
            for t, frame, expect in steps:
                # The time shown since the previous host frame, counted from when the
                # device had answered it (its answer comes after it acted).
                time.sleep(max(answered_at + (t - previous_t) - time.monotonic(), 0.0))
                previous_t = t
                bus.send(frame)
                answered += [(f.arbitration_id, bytes(f.data)) for f in bus.frames(expect)]
                answered_at = time.monotonic()
    finally:
        bus.close()
    listed = [(f.arbitration_id, bytes(f.data)) for _, f, who in session if who == "device"]
    assert answered == listed


def test_the_page_states_the_timings_of_drivers_timeouts():
    text = " ".join(TEXT.split())
    for name, seconds in (
        ("PAIR_TIMEOUT_S", timeouts.PAIR_TIMEOUT_S),
        ("IDLE_TIMEOUT_S", timeouts.IDLE_TIMEOUT_S),
        ("HEARTBEAT_PERIOD_S", timeouts.HEARTBEAT_PERIOD_S),
        ("REPLY_TIMEOUT_S", timeouts.REPLY_TIMEOUT_S),
    ):
        shown = f"{seconds * 1000:g} ms" if seconds < 1 else f"{seconds:g} s"
        assert re.search(rf"{re.escape(shown)}\**[^.]*?`{name}`", text), (name, shown)
    assert f"**{timeouts.RETRIES} resends**" in text


def test_the_limits_of_the_frame_format_are_the_dbcs():
    limits = frame_limits()
    assert (limits.steps_min, limits.steps_max) == (-(1 << 23), (1 << 23) - 1)
    assert limits.pot_max == 65535
    assert (limits.heartbeat_unit_ms, limits.heartbeat_max_ms) == (10, 2550)
    text = " ".join(TEXT.split())
    assert "−8 388 608 .. +8 388 607 steps" in text and "0 .. 65 535 counts" in text
    assert "0 .. 2 550 ms in 10 ms units" in text
    steps = [(s.minimum, s.maximum) for m in DB.messages for s in m.signals if s.unit == "steps"]
    assert set(steps) == {(limits.steps_min, limits.steps_max)}  # every step field alike

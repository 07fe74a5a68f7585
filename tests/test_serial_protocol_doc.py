"""docs/serial-protocol.md is the firmware author's specification: every frame in it
carries its right CRC, its rig table and timings are the code's, and its example
sessions are what `cts firmware-sim` answers, started from the command line."""

from __future__ import annotations

import re
import time
from pathlib import Path

from backends import RIG
from firmware_sim_support import LineClient, firmware_sim

from drivers import timeouts
from drivers.serial.codec import frame
from drivers.serial.crc import crc16
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_device

DOC = Path(__file__).resolve().parents[1] / "docs" / "serial-protocol.md"
_SPEAKER = re.compile(r"^(host|device|observer):\s+")
_FRAME = re.compile(r"([\x20-\x29\x2b-\x7e]+)\*([0-9A-F?]{4})$")
_INLINE = re.compile(r"`([^`*]+)\*([0-9A-F?]{4})`")
DAMAGED = "(damaged on the way)"


def _strip(line: str) -> str:
    """A code-block line without its speaker and its note (four spaces, then `(`)."""
    line = _SPEAKER.sub("", line.strip())
    return line.split("    (", 1)[0].rstrip()


def doc_frames(text: str) -> list[tuple[str, str]]:
    """Every (payload, CRC digits) on the page: code-block lines ending in `*CCCC`
    (lines marked as damaged aside) and inline `PAYLOAD*CCCC`."""
    found: list[tuple[str, str]] = []
    in_code = False
    for raw in text.splitlines():
        if raw.startswith("```"):
            in_code = not in_code
            continue
        if in_code:
            if DAMAGED in raw:
                continue
            match = _FRAME.fullmatch(_strip(raw))
            if match:
                found.append((match.group(1), match.group(2)))
        else:
            inline = [(m.group(1), m.group(2)) for m in _INLINE.finditer(raw)]
            found += [(p, c) for p, c in inline if p != "PAYLOAD"]  # the form itself
    return found


def test_every_frame_on_the_page_has_its_crc():
    frames = doc_frames(DOC.read_text())
    assert len(frames) > 60
    wrong = [(p, c) for p, c in frames if c != f"{crc16(p.encode()):04X}"]
    assert wrong == []


def code_block_after(text: str, heading_or_line: str) -> list[str]:
    """The lines of the first code block after `heading_or_line`."""
    block = text.split(heading_or_line, 1)[1].split("```", 2)[1]
    return [line for line in block.splitlines()[1:] if line.strip()]


def replay(client: LineClient, lines: list[str]) -> tuple[list[str], list[str]]:
    """Send the page's host (or observer) lines, each at least its "(N ms later)" after
    the previous one, and read as many lines as the page lists after each: (what the
    device answered, what the page lists)."""
    expected: list[str] = []
    answered: list[str] = []
    pending = 0  # device lines the page lists after the last host line
    for raw in [*lines, "host: <end>"]:
        wait = re.fullmatch(r"\((\d+) ms later\)", raw.strip())
        if raw.startswith("device:"):
            expected.append(_strip(raw))
            pending += 1
            continue
        answered += client.lines(pending)
        pending = 0
        if wait:
            time.sleep(int(wait.group(1)) / 1000)
            continue
        line = _strip(raw)
        if line == "<end>":
            break
        client.send(b"\x18" if line == "<0x18>" else (line + "\n").encode())
    return answered, expected


def test_the_example_sessions_are_what_cts_firmware_sim_answers():
    text = DOC.read_text()
    start = "`cts firmware-sim --tcp 7000 --ideal`"
    assert start in text  # the page says how it is started; here on any free port
    with firmware_sim("--tcp", "0", "--ideal") as url:
        host = LineClient(url)
        observer = None
        try:
            answered, expected = replay(host, code_block_after(text, "## An example session"))
            assert answered == expected
            observer = LineClient(url)
            answered, expected = replay(observer, code_block_after(text, "is an\nobserver;"))
            assert answered == expected
        finally:
            host.close()
            if observer is not None:
                observer.close()


def test_the_frame_helper_agrees_with_the_page():
    assert frame("01 HOME") == b"01 HOME*73E9\n"
    assert crc16(b"123456789") == 0x29B1


def _table(text: str, heading: str) -> list[dict[str, str]]:
    """The first markdown table after `heading`, as rows by column name."""
    lines = text.split(heading, 1)[1].splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    block = []
    for line in lines[first:]:
        if not line.startswith("|"):
            break
        block.append([c.strip() for c in line.strip().strip("|").split("|")])
    return [dict(zip(block[0], cells, strict=True)) for cells in block[2:]]


def test_the_rig_table_is_the_shipped_rig_and_what_the_device_enforces():
    rows = _table(DOC.read_text(), "## The rig's parameters")
    device = sim_device(RIG, VirtualClock())
    low, high = device.step_limits
    assert [r["mover"] for r in rows] == ["dx", "dyf", "dym"]
    for i, (row, axis) in enumerate(zip(rows, RIG.axes, strict=True)):
        assert row["stroke, mm"] == f"{axis.stroke_mm.min:g}..{axis.stroke_mm.max:g}"
        assert float(row["steps per mm"]) == axis.steps_per_mm
        assert row["targets allowed, steps (RANGE beyond)"] == f"{low[i]}..{high[i]}"
        assert float(row["max speed, mm/s"]) == axis.max_speed_mm_s
        assert float(row["max acceleration, mm/s²"]) == axis.max_accel_mm_s2
        assert float(row["backlash, mm"]) == axis.backlash_mm
        assert float(row["potentiometer counts at 0 mm"]) == axis.pot.counts_at_zero
        assert float(row["counts per mm"]) == axis.pot.counts_per_mm
        assert int(row["ADC bits"]) == axis.pot.adc_bits


def test_the_page_states_the_timings_of_drivers_timeouts():
    text = " ".join(DOC.read_text().split())
    ms = {
        "LINE_TIMEOUT_S": timeouts.LINE_TIMEOUT_S,
        "IDLE_TIMEOUT_S": timeouts.IDLE_TIMEOUT_S,
        "HEARTBEAT_PERIOD_S": timeouts.HEARTBEAT_PERIOD_S,
        "REPLY_TIMEOUT_S": timeouts.REPLY_TIMEOUT_S,
        "POLL_S": timeouts.POLL_S,
        "WATCHDOG_S": timeouts.WATCHDOG_S,
        "HOME_TIMEOUT_S": timeouts.HOME_TIMEOUT_S,
    }
    for name, seconds in ms.items():
        shown = f"{seconds * 1000:g} ms" if seconds < 1 else f"{seconds:g} s"
        assert re.search(rf"{re.escape(shown)}\**[^.]*?`{name}`", text), (name, shown)
    assert f"**{timeouts.RETRIES} resends**" in text and "`RETRIES`" in text

"""docs/serial-protocol.md is the firmware author's specification: every frame in it
carries its right CRC, and its example session is what the reference firmware does."""

from __future__ import annotations

import re
from pathlib import Path

from backends import RIG

from drivers.serial.codec import frame
from drivers.serial.crc import crc16
from drivers.serial.firmware import SerialFirmware
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams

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


def session_lines(text: str) -> list[str]:
    """The code block after the heading "An example session"."""
    block = text.split("## An example session", 1)[1].split("```", 2)[1]
    return [line for line in block.splitlines()[1:] if line.strip()]


def test_the_example_session_is_what_the_firmware_answers():
    clock = VirtualClock()
    device = sim_device(
        RIG,
        clock,
        SimParams(
            initial_mm=(10.0, 0.0, 0.0),
            # The page was written from the simulator as an ideal rig: no repeatability scatter.
            positioning_scatter_mm=0.0,
            backlash_variation_mm=0.0,
            pot_inl_fraction=0.0,
            pot_drift_counts_per_h=0.0,
        ),
        heartbeat_timeout_s=0.5,
    )
    device._wall_s = clock.now_s  # the watchdog on the session's own time
    fw = SerialFirmware(device, clock=clock.now_s)
    expected: list[str] = []
    answered: list[str] = []
    for raw in session_lines(DOC.read_text()):
        wait = re.fullmatch(r"\((\d+) ms later\)", raw.strip())
        if wait:
            clock.sleep(int(wait.group(1)) / 1000)
            device.tick()
            continue
        line = _strip(raw)
        if raw.startswith("device:"):
            expected.append(line)
            continue
        assert raw.startswith("host:"), raw
        data = b"\x18" if line == "<0x18>" else (line + "\n").encode()
        answered += fw.feed(data).decode().splitlines()
        clock.sleep(0.005)  # each exchange takes a few ms
        device.tick()
    assert answered == expected


def test_the_frame_helper_agrees_with_the_page():
    assert frame("01 HOME") == b"01 HOME*73E9\n"
    assert crc16(b"123456789") == 0x29B1

"""The device side of the serial protocol: bytes in, bytes out, around a `DeviceCore`.

`SerialFirmware.feed` and `poll` are pure (no I/O; time is an argument), so they
can be fuzzed; `servers.py` puts one per connection behind a pseudo-terminal
or a TCP port.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ..messages import FrameError, Nak, Op, Reply
from ..sim.device import DeviceCore
from ..timeouts import LINE_TIMEOUT_S
from .codec import ESTOP_BYTE, MAX_LINE_BYTES, check_line, encode_reply, parse_command
from .codec import encode_estop_notice as _estop_notice

_SYNTAX = Reply(nak=Nak.SYNTAX)
_CRC = Reply(nak=Nak.CRC)


class SerialFirmware:
    """One connection's line assembly, the real-time e-stop byte, the answers to damaged
    lines, and the link faults to inject. `connection` is the wire's connection id
    (0 for a pty or a serial line; one per TCP client)."""

    def __init__(
        self,
        device: DeviceCore,
        connection: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.device = device
        self.connection = connection
        self._clock = clock
        self._line = bytearray()
        self._length = 0  # bytes of the line so far, stored or not (beyond MAX_LINE_BYTES)
        self._last_byte_s = 0.0
        self.frames_in = 0  # valid command frames received

    def feed(self, data: bytes, now_s: float | None = None) -> bytes:
        """Process received bytes (arrived at `now_s`); return the bytes to send back."""
        now = self._clock() if now_s is None else now_s
        faults = self.device.link_faults
        if faults.link_dead:
            return b""
        out = bytearray(self.poll(now))
        for byte in data:
            if byte == ESTOP_BYTE:
                # Real time: acted on at once, wherever it falls, never part of a line.
                self.device.estop()
                out += _estop_notice()
                continue
            if byte == 0x0A:  # end of line
                out += self._end_line()
                if faults.link_dead:
                    return b""
                continue
            if self._length < MAX_LINE_BYTES + 1:
                self._line.append(byte)  # one past the limit: enough to know it is too long
            self._length += 1
            self._last_byte_s = now
        return bytes(out)

    def poll(self, now_s: float | None = None) -> bytes:
        """Called by the server loop: a partial line silent for LINE_TIMEOUT_S is dropped
        and answered `-- NAK SYNTAX`, so a fragment never merges into the next line."""
        now = self._clock() if now_s is None else now_s
        if self._length == 0 or now - self._last_byte_s <= LINE_TIMEOUT_S:
            return b""
        self._clear()
        if self.device.link_faults.link_dead:
            return b""
        return self._send(None, _SYNTAX)

    def _clear(self) -> None:
        self._line.clear()
        self._length = 0

    def _end_line(self) -> bytes:
        line, length = bytes(self._line), self._length
        self._clear()
        if line in (b"", b"\r"):
            return b""  # an empty line (LF or CR LF): ignored, no answer
        if length > MAX_LINE_BYTES:
            return self._send(None, _SYNTAX)  # stored no further, answered once here
        return self._line_reply(line)

    def _line_reply(self, line: bytes) -> bytes:
        try:
            payload = check_line(line)
        except FrameError as exc:
            # A damaged line may have been anything: it is never executed, never feeds the
            # watchdog, and the NAK makes the host resend at once.
            return self._send(None, _CRC if exc.crc else _SYNTAX)
        if self.device.link_faults.take_lost_command():
            return b""  # lost on the way in: the device never saw it
        # It passed its CRC: it came from this connection's host (watchdog, idle time).
        self.device.heard(self.connection)
        try:
            seq, command = parse_command(payload)
        except FrameError as exc:
            return self._send(exc.seq, Reply(nak=exc.nak))
        faults = self.device.link_faults
        faults.count_command()
        if faults.link_dead:
            return b""
        self.frames_in += 1
        reply = self.device.handle(seq, command, self.connection)
        return self._send(seq, reply, command.op)

    def _send(self, seq: int | None, reply: Reply, op: Op | None = None) -> bytes:
        faults = self.device.link_faults
        if faults.take_drop():
            return b""
        data = encode_reply(seq, reply, op)
        if faults.take_corrupt():
            # Flip a bit in the payload: the CRC no longer matches.
            data = bytes([data[0] ^ 0x01]) + data[1:]
        return data

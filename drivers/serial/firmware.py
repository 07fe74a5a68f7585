"""The device side of the serial protocol: bytes in, bytes out, around a `DeviceCore`.

`SerialFirmware.feed` is pure (no I/O), so it can be fuzzed; `servers.py`
puts it behind a pseudo-terminal or a TCP port.
"""

from __future__ import annotations

from ..messages import FrameError, Reply
from ..sim.device import DeviceCore
from .codec import ESTOP_BYTE, MAX_LINE_BYTES, decode_command, encode_reply
from .codec import encode_estop_notice as _estop_notice


class SerialFirmware:
    """Line assembly, the real-time e-stop byte, NAKs, and the link faults to inject."""

    def __init__(self, device: DeviceCore) -> None:
        self.device = device
        self._line = bytearray()
        self._overflow = False
        self.frames_in = 0  # valid command frames received

    def feed(self, data: bytes) -> bytes:
        """Process received bytes; return the bytes to send back."""
        faults = self.device.link_faults
        if faults.link_dead:
            return b""
        out = bytearray()
        for byte in data:
            if byte == ESTOP_BYTE:
                # Real time: acted on at once, wherever it falls, never buffered.
                self.device.estop()
                out += _estop_notice()
                continue
            if byte == 0x0A:  # end of line
                if not self._overflow and self._line:
                    out += self._line_reply(bytes(self._line))
                self._line.clear()
                self._overflow = False
                if faults.link_dead:
                    return b""
                continue
            if len(self._line) >= MAX_LINE_BYTES:
                self._overflow = True  # discard the whole line, answer nothing
                continue
            self._line.append(byte)
        return bytes(out)

    def _line_reply(self, line: bytes) -> bytes:
        try:
            seq, command = decode_command(line)
        except FrameError as exc:
            # A corrupted line may have been anything: only a CRC-valid line
            # is ever executed, and the NAK makes the host resend at once.
            return self._send(exc.seq, Reply(nak=exc.nak))
        faults = self.device.link_faults
        faults.count_command()
        if faults.link_dead:
            return b""
        self.frames_in += 1
        return self._send(seq, self.device.handle(seq, command))

    def _send(self, seq: int | None, reply: Reply) -> bytes:
        faults = self.device.link_faults
        if faults.take_drop():
            return b""
        data = encode_reply(seq, reply)
        if faults.take_corrupt():
            # Flip a bit in the payload: the CRC no longer matches.
            data = bytes([data[0] ^ 0x01]) + data[1:]
        return data

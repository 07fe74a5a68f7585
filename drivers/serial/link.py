"""The host side of the serial protocol over pyserial (`--driver serial:PORT`)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import serial

from ..link import RESEND, Resend, RetryingLink, TransportClosed, WallClock
from ..messages import Command, Nak, Reply
from ..timeouts import HEARTBEAT_PERIOD_S, REPLY_TIMEOUT_S, RETRIES, WRITE_TIMEOUT_S
from .codec import ESTOP_BYTE, MAX_LINE_BYTES, decode_answer, encode_command

_READ_SLICE_S = 0.005  # each read blocks at most this long; reconfiguring it costs a syscall


class SerialLink(RetryingLink[bytes, bytes], WallClock):
    """Frames, sequence numbers, CRC and bounded retries on a pyserial port or URL.

    The retry loop is `RetryingLink`'s. Every read runs against this link's own
    deadline (pyserial's inter_byte_timeout is unreliable on POSIX); writes
    have `write_timeout_s`.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 115200,
        reply_timeout_s: float = REPLY_TIMEOUT_S,
        retries: int = RETRIES,
        heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
        write_timeout_s: float = WRITE_TIMEOUT_S,
    ) -> None:
        RetryingLink.__init__(self, f"serial:{port}", reply_timeout_s, retries, heartbeat_period_s)
        WallClock.__init__(self)
        self.port = port
        self.baudrate = baudrate
        self.write_timeout_s = write_timeout_s
        self._ser: serial.SerialBase | None = None
        self._buf = bytearray()

    def open(self) -> None:
        try:
            self._ser = serial.serial_for_url(
                self.port,
                baudrate=self.baudrate,
                timeout=_READ_SLICE_S,
                write_timeout=self.write_timeout_s,
                # One host per serial line: a second program on the port would take half
                # of the first one's bytes. (TCP connections are the device's to sort.)
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            if "exclusively lock" in str(exc):
                raise TransportClosed(
                    f"{self.port} is open in another program (a campaign?): one host per "
                    "serial line; watch a campaign's rig over TCP (firmware-sim --tcp, or a "
                    "serial-over-IP bridge)"
                ) from None
            raise TransportClosed(str(exc)) from None
        sock = getattr(self._ser, "_socket", None)  # socket:// URLs: no Nagle delay on frames
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    # --- the wire, for RetryingLink -----------------------------------------------------

    def _encode(self, seq: int, command: Command) -> list[bytes]:
        return [encode_command(seq, command)]

    def _send(self, frame: bytes) -> None:
        ser = self._require()
        try:
            ser.write(frame)
        except serial.SerialTimeoutException:
            raise TransportClosed(f"write timed out after {self.write_timeout_s:g} s") from None
        except (serial.SerialException, OSError) as exc:
            raise TransportClosed(str(exc)) from None

    def _receive(self, deadline: float) -> bytes | None:
        return self._read_line(deadline)

    def _reply_reader(self, seq: int, command: Command) -> Callable[[bytes], Reply | Resend | None]:
        def read(line: bytes) -> Reply | Resend | None:
            answer = decode_answer(line, self.now_s())
            if answer.seq is None and answer.reply.nak in (Nak.CRC, Nak.SYNTAX):
                return RESEND  # the device received our line damaged
            if not answer.answers(seq, command.op):
                return None  # a late answer to another command or attempt, or a notice
            return answer.reply

        return read

    def _send_estop_frame(self) -> None:
        ser = self._ser
        if ser is not None:
            ser.write(bytes([ESTOP_BYTE]))
            ser.flush()

    def _read_line(self, deadline: float) -> bytes | None:
        """One line (without its newline), or None at the deadline."""
        ser = self._require()
        while True:
            newline = self._buf.find(b"\n")
            if newline >= 0:
                line = bytes(self._buf[:newline])
                del self._buf[: newline + 1]
                return line
            if len(self._buf) > 4 * MAX_LINE_BYTES:
                self._buf.clear()  # garbage without newlines: drop it
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            try:
                # The port's own timeout is one short slice; the deadline is ours.
                chunk = ser.read(max(1, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError) as exc:
                raise TransportClosed(str(exc) or "port closed") from None
            self._buf += chunk

    def _require(self) -> serial.SerialBase:
        if self._ser is None:
            raise TransportClosed("port not open")
        return self._ser

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:
                pass

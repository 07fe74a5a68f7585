"""`cts firmware-sim` started as a user starts it (the installed command, in its own
process), and the two wires to talk to it from a test: a TCP socket for the serial
protocol, and python-can's `serial` interface on a pseudo-terminal for CAN (the
framing of `can.interfaces.serial`, written and read by hand on the pty's master)."""

from __future__ import annotations

import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
import tty
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import can

CTS = Path(sys.executable).with_name("cts")  # the entry point pip installed


@contextmanager
def firmware_sim(*args: str) -> Iterator[str]:
    """`cts firmware-sim ARGS`; yields the first line it prints (where it serves)."""
    proc = subprocess.Popen(
        [str(CTS), "firmware-sim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "cts firmware-sim printed nothing within 30 s"
        where = proc.stdout.readline().strip()
        assert where, proc.stderr.read() if proc.stderr else "no output"
        yield where
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class LineClient:
    """One TCP connection to the serial firmware: lines out, lines in."""

    def __init__(self, url: str) -> None:
        host, port = url.removeprefix("socket://").rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=5.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = b""

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def lines(self, n: int, timeout_s: float = 5.0) -> list[str]:
        """The next `n` lines (without their LF)."""
        out: list[str] = []
        deadline = time.monotonic() + timeout_s
        while len(out) < n:
            if b"\n" in self._buf:
                line, _, self._buf = self._buf.partition(b"\n")
                out.append(line.decode("ascii"))
                continue
            self.sock.settimeout(max(deadline - time.monotonic(), 0.001))
            try:
                chunk = self.sock.recv(4096)
            except TimeoutError:
                break
            if not chunk:
                break
            self._buf += chunk
        return out

    def close(self) -> None:
        self.sock.close()


class PtyCanBus:
    """The other end of python-can's `serial` interface: a pty whose slave `path` the
    firmware simulator opens (`--can serial:PATH`), framed as can.interfaces.serial frames
    them: 0xAA, a 4-byte timestamp, the DLC, the 4-byte identifier, the data, 0xBB."""

    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._buf = b""

    def send(self, msg: can.Message) -> None:
        ident = msg.arbitration_id | (0x40000000 if msg.is_remote_frame else 0)
        frame = b"\xaa" + struct.pack("<I", 0) + bytes([msg.dlc]) + struct.pack("<I", ident)
        os.write(self.master, frame + bytes(msg.data) + b"\xbb")

    def frames(self, n: int, timeout_s: float = 5.0) -> list[can.Message]:
        out: list[can.Message] = []
        deadline = time.monotonic() + timeout_s
        while len(out) < n:
            msg = self._parse()
            if msg is not None:
                out.append(msg)
                continue
            remaining = deadline - time.monotonic()
            ready, _, _ = select.select([self.master], [], [], max(remaining, 0))
            if not ready:
                break
            self._buf += os.read(self.master, 4096)
        return out

    def _parse(self) -> can.Message | None:
        start = self._buf.find(b"\xaa")
        if start < 0 or len(self._buf) < start + 10:
            return None
        dlc = self._buf[start + 5]
        end = start + 10 + dlc
        if len(self._buf) < end + 1:
            return None
        (ident,) = struct.unpack("<I", self._buf[start + 6 : start + 10])
        data = self._buf[start + 10 : end]
        self._buf = self._buf[end + 1 :]
        return can.Message(arbitration_id=ident & 0x7FF, data=data, is_extended_id=False)

    def close(self) -> None:
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

"""The serial firmware simulator behind a pseudo-terminal or a TCP port (`cts firmware-sim`)."""

from __future__ import annotations

import os
import select
import socket
import threading
import tty
from typing import Self

from ..sim.device import DeviceCore
from .firmware import SerialFirmware

_TICK_S = 0.002  # the firmware loop's period: watchdog and events at least this often


class _Server:
    """A firmware loop on a thread: read, feed, write, tick."""

    def __init__(self, device: DeviceCore) -> None:
        self.device = device
        self.firmware = SerialFirmware(device)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)

    def start(self) -> Self:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._close_fds()

    def wait(self) -> None:
        """Block until closed (Ctrl-C in the caller interrupts)."""
        while self._thread.is_alive():
            self._thread.join(timeout=0.2)

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        raise NotImplementedError

    def _close_fds(self) -> None:
        raise NotImplementedError

    def _serve_fd(self, fd: int) -> bool:
        """Serve one readable fd until it closes; False when the server is stopping."""
        while not self._stop.is_set():
            self.device.tick()
            try:
                ready, _, _ = select.select([fd], [], [], _TICK_S)
            except (OSError, ValueError):
                return False
            if not ready:
                continue
            try:
                data = os.read(fd, 4096)
            except OSError:
                return True
            if not data:
                return True
            reply = self.firmware.feed(data)
            if reply:
                try:
                    _write_all(fd, reply)
                except OSError:
                    return True
        return False


def _write_all(fd: int, data: bytes) -> None:
    while data:
        written = os.write(fd, data)
        data = data[written:]


class PtyServer(_Server):
    """The firmware on the master side of a pseudo-terminal; `device_path` is the slave."""

    def __init__(self, device: DeviceCore) -> None:
        super().__init__(device)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.device_path = os.ttyname(self._slave)

    def disconnect(self) -> None:
        """Pull the cable: close the pty, the host sees its port fail; the firmware runs on."""
        self._close_fds()

    def _run(self) -> None:
        if self._master is not None:
            self._serve_fd(self._master)
        while not self._stop.wait(_TICK_S):  # unplugged: the watchdog still runs
            self.device.tick()

    def _close_fds(self) -> None:
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            if fd is not None:
                setattr(self, name, None)
                try:
                    os.close(fd)
                except OSError:
                    pass


class TcpServer(_Server):
    """The firmware on 127.0.0.1:PORT for `serial:socket://127.0.0.1:PORT`; one client at a time."""

    def __init__(self, device: DeviceCore, port: int, host: str = "127.0.0.1") -> None:
        super().__init__(device)
        self._listener: socket.socket | None = socket.create_server((host, port))
        self.port = self._listener.getsockname()[1]
        self._client: socket.socket | None = None

    def disconnect(self) -> None:
        """Drop the current client (a pulled cable); the server keeps listening."""
        client = self._client
        if client is not None:
            try:
                client.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _run(self) -> None:
        while not self._stop.is_set():
            listener = self._listener
            if listener is None:
                return
            self.device.tick()
            try:
                ready, _, _ = select.select([listener], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            client, _ = listener.accept()
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = client
            self.firmware = SerialFirmware(self.device)  # a fresh line buffer per client
            try:
                self._serve_fd(client.fileno())
            finally:
                self._client = None
                client.close()

    def _close_fds(self) -> None:
        self.disconnect()
        if self._listener is not None:
            self._listener.close()
            self._listener = None

"""The serial firmware simulator behind a pseudo-terminal or a TCP port (`cts firmware-sim`)."""

from __future__ import annotations

import itertools
import os
import select
import socket
import threading
import tty
from dataclasses import dataclass
from typing import Self

from ..sim.device import DeviceCore
from ..timeouts import IDLE_TIMEOUT_S
from .firmware import SerialFirmware

_TICK_S = 0.002  # the firmware loop's period: watchdog, line timeouts, events this often
_SEND_TIMEOUT_S = 1.0  # a client that does not read its replies this long is dropped


class _Server:
    """A firmware loop on a thread."""

    def __init__(self, device: DeviceCore) -> None:
        self.device = device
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


def _write_all(fd: int, data: bytes) -> None:
    while data:
        written = os.write(fd, data)
        data = data[written:]


class PtyServer(_Server):
    """The firmware on the master side of a pseudo-terminal; `device_path` is the slave.
    A pty is one connection (id 0)."""

    def __init__(self, device: DeviceCore) -> None:
        super().__init__(device)
        self.firmware = SerialFirmware(device, connection=0)
        self._master: int | None
        self._slave: int | None
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.device_path = os.ttyname(self._slave)

    def disconnect(self) -> None:
        """Pull the cable: close the pty, the host sees its port fail; the firmware runs on."""
        self._close_fds()

    def _run(self) -> None:
        if self._master is not None:
            self._serve(self._master)
        self.device.connection_closed(0)
        while not self._stop.wait(_TICK_S):  # unplugged: the watchdog still runs
            self.device.tick()

    def _serve(self, fd: int) -> None:
        """Serve the master until it fails or the server stops."""
        while not self._stop.is_set():
            self.device.tick()
            try:
                ready, _, _ = select.select([fd], [], [], _TICK_S)
                data = os.read(fd, 4096) if ready else None
                if data == b"":
                    return  # the other side is gone
                reply = self.firmware.poll() if data is None else self.firmware.feed(data)
                if reply:
                    _write_all(fd, reply)
            except (OSError, ValueError):
                return

    def _close_fds(self) -> None:
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            if fd is not None:
                setattr(self, name, None)
                try:
                    os.close(fd)
                except OSError:
                    pass


@dataclass
class _Client:
    """One TCP connection: its socket, its connection id and its own line assembly."""

    sock: socket.socket
    connection: int
    firmware: SerialFirmware


class TcpServer(_Server):
    """The firmware on 127.0.0.1:PORT for `serial:socket://127.0.0.1:PORT`.

    Every connection is served at once (one select over all sockets), so nothing
    a connection sends waits in a kernel buffer to be executed later: an
    observer's command is refused `NAK CONTROLLER` when it arrives, and its
    e-stop byte acts at once. A connection silent for `idle_timeout_s` (no
    frame passing its CRC) is closed; closing releases the controller role.
    """

    def __init__(
        self,
        device: DeviceCore,
        port: int,
        host: str = "127.0.0.1",
        idle_timeout_s: float = IDLE_TIMEOUT_S,
    ) -> None:
        super().__init__(device)
        self.idle_timeout_s = idle_timeout_s
        self._listener: socket.socket | None = socket.create_server((host, port))
        self.port = self._listener.getsockname()[1]
        self._clients: dict[socket.socket, _Client] = {}
        self._ids = itertools.count(1)  # 0 is the single-connection wires' id
        self._lock = threading.Lock()  # the client table, shared with disconnect()

    @property
    def connections(self) -> int:
        """How many clients are connected now."""
        with self._lock:
            return len(self._clients)

    def disconnect(self) -> None:
        """Drop every client (a pulled cable); the server keeps listening."""
        with self._lock:
            clients = list(self._clients.values())
        for client in clients:
            try:
                client.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _run(self) -> None:
        try:
            while not self._stop.is_set() and self._listener is not None:
                self._step(self._listener)
        finally:
            with self._lock:
                clients = list(self._clients.values())
            for client in clients:
                self._drop(client)

    def _step(self, listener: socket.socket) -> None:
        self.device.tick()
        with self._lock:
            socks = list(self._clients)
        try:
            ready, _, _ = select.select([listener, *socks], [], [], _TICK_S)
        except (OSError, ValueError):
            self._stop.set()
            return
        for sock in ready:
            if sock is listener:
                self._accept(listener)
                continue
            client = self._clients.get(sock)
            if client is None:
                continue
            try:
                data = sock.recv(4096)
            except OSError:
                data = b""
            if not data:
                self._drop(client)
                continue
            self._reply(client, client.firmware.feed(data))
        with self._lock:
            clients = list(self._clients.values())
        for client in clients:
            self._reply(client, client.firmware.poll())
            if self.device.idle_s(client.connection) > self.idle_timeout_s:
                self._drop(client)  # silent too long: it loses the controller role too

    def _accept(self, listener: socket.socket) -> None:
        try:
            sock, _ = listener.accept()
        except OSError:
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(_SEND_TIMEOUT_S)
        connection = next(self._ids)
        client = _Client(sock, connection, SerialFirmware(self.device, connection))
        self.device.connection_opened(connection)
        with self._lock:
            self._clients[sock] = client

    def _reply(self, client: _Client, data: bytes) -> None:
        if not data:
            return
        try:
            client.sock.sendall(data)
        except OSError:
            self._drop(client)

    def _drop(self, client: _Client) -> None:
        with self._lock:
            if self._clients.pop(client.sock, None) is None:
                return
        self.device.connection_closed(client.connection)
        try:
            client.sock.close()
        except OSError:
            pass

    def _close_fds(self) -> None:
        self.disconnect()
        if self._listener is not None:
            self._listener.close()
            self._listener = None

"""Test helpers: a driver against the firmware simulator on each backend, with a record
of every command the host put on the wire."""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass, field

import can

from drivers.can.codec import CommandAssembler
from drivers.can.firmware import CanFirmwareServer
from drivers.host import HostDriver
from drivers.messages import Command, Op
from drivers.serial.codec import decode_command
from drivers.serial.servers import PtyServer, TcpServer
from drivers.sim.clock import ScaledClock
from drivers.sim.device import DeviceCore
from drivers.sim.link import SimLink
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams
from drivers.uri import make_driver
from schemas.rig import load_rig

RIG = load_rig("ttp")
BACKENDS = ("sim", "serial-pty", "serial-tcp", "can")
WIRED = ("serial-pty", "serial-tcp", "can")
_channels = itertools.count()


def unique_channel() -> str:
    return f"cts-test-{os.getpid()}-{next(_channels)}"


@dataclass
class Rigged:
    """A connected driver, the simulated device behind it, and what the host sent."""

    driver: HostDriver
    device: DeviceCore
    sent: list[Command] = field(default_factory=list)
    server: object = None
    closers: list = field(default_factory=list)

    def ops_sent(self) -> list[Op]:
        return [c.op for c in self.sent]

    def ops_since(self, mark: int) -> list[Op]:
        return [c.op for c in self.sent[mark:]]

    def close(self) -> None:
        self.driver.close()
        for close in reversed(self.closers):
            close()


def _record_serial(driver: HostDriver, sent: list[Command]) -> None:
    ser = driver.link._ser  # type: ignore[attr-defined]
    original = ser.write
    pending = bytearray()

    def write(data):
        pending.extend(data)
        while b"\n" in pending:
            line, _, rest = bytes(pending).partition(b"\n")
            pending[:] = rest
            line = line.replace(b"\x18", b"")
            _, command = decode_command(line)
            sent.append(command)
        return original(data)

    ser.write = write


def _record_can(driver: HostDriver, sent: list[Command]) -> None:
    link = driver.link
    original = link._send  # type: ignore[attr-defined]
    assembler = CommandAssembler()

    def send(frame: can.Message) -> None:
        result = assembler.feed(frame, time.monotonic())
        if result is not None and isinstance(result[2], Command):
            sent.append(result[2])
        original(frame)

    link._send = send  # type: ignore[attr-defined]


def start(
    kind: str,
    *,
    scale: float = 200.0,
    heartbeat_timeout_s: float = 2.5,  # CAN announces at most 2.55 s
    initial_mm: tuple[float, float, float] = (10.0, 0.0, 0.0),
    reply_timeout_s: float = 0.2,
    home: bool = True,
    params: SimParams | None = None,
) -> Rigged:
    clock = ScaledClock(scale)
    params = params or SimParams(initial_mm=initial_mm)
    device = sim_device(RIG, clock, params, heartbeat_timeout_s=heartbeat_timeout_s)
    sent: list[Command] = []
    closers: list = []
    server = None
    if kind == "sim":
        link = SimLink(device, clock)
        original = device.handle

        def handle(seq, command, connection=0):
            sent.append(command)
            return original(seq, command, connection)

        device.handle = handle  # type: ignore[method-assign]
        driver = HostDriver(link, RIG)
    elif kind in ("serial-pty", "serial-tcp"):
        if kind == "serial-pty":
            server = PtyServer(device).start()
            spec = f"serial:{server.device_path}"
        else:
            server = TcpServer(device, 0).start()
            spec = f"serial:socket://127.0.0.1:{server.port}"
        closers.append(server.close)
        driver = make_driver(spec, RIG, reply_timeout_s=reply_timeout_s, heartbeat_period_s=0.05)
    elif kind == "can":
        channel = unique_channel()
        server = CanFirmwareServer(device, "virtual", channel).start()
        closers.append(server.close)
        driver = make_driver(
            f"can:virtual:{channel}", RIG, reply_timeout_s=reply_timeout_s, heartbeat_period_s=0.05
        )
    else:
        raise ValueError(kind)
    driver.connect()
    if kind.startswith("serial"):
        _record_serial(driver, sent)
    if kind == "can":
        _record_can(driver, sent)
    rigged = Rigged(driver, device, sent, server, closers)
    if home:
        driver.home().wait(timeout_s=10.0)
    return rigged


def wait_until(predicate, timeout_s: float = 10.0, what: str = "condition") -> None:
    """Poll a condition (a generous deadline, never a timing assertion)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not reached within {timeout_s} s")
        time.sleep(0.005)


def device_still(device: DeviceCore) -> bool:
    with device.lock:
        device.model.advance()
        return not device.model.moving

"""Test helpers: a driver against the firmware simulator on each backend, with a record
of every command the host put on the wire."""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass, field

from drivers.can.codec import CommandAssembler
from drivers.can.firmware import CanFirmwareServer
from drivers.host import HostDriver
from drivers.link import ESTOP_SENT, RetryingLink
from drivers.messages import Command, Op
from drivers.options import CanOptions, SerialOptions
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
    trace: list[tuple[float, str, object]] = field(default_factory=list)  # (time, who, frame)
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


def _recorder(kind: str, sent: list[Command], trace: list[tuple[float, str, object]]):
    """A wire tap (drivers.link.WireTap) keeping every frame with its time, and the host's
    commands as they went on the wire."""
    assembler = CommandAssembler()

    def tap(who: str, frame: object) -> None:
        trace.append((time.monotonic(), who, frame))
        if who != "host" or frame == ESTOP_SENT:
            return
        if kind == "sim":
            sent.append(frame[1])  # type: ignore[index]
        elif kind == "can":
            result = assembler.feed(frame, time.monotonic())  # type: ignore[arg-type]
            if result is not None and isinstance(result[2], Command):
                sent.append(result[2])
        else:
            sent.append(decode_command(frame.rstrip(b"\n"))[1])  # type: ignore[union-attr]

    return tap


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
    wire = {"reply_timeout_s": reply_timeout_s, "heartbeat_period_s": 0.05}
    clock = ScaledClock(scale)
    params = params or SimParams(initial_mm=initial_mm)
    device = sim_device(RIG, clock, params, heartbeat_timeout_s=heartbeat_timeout_s)
    sent: list[Command] = []
    trace: list[tuple[float, str, object]] = []
    closers: list = []
    server = None
    if kind == "sim":
        driver = HostDriver(SimLink(device, clock), RIG)
    elif kind in ("serial-pty", "serial-tcp"):
        if kind == "serial-pty":
            server = PtyServer(device).start()
            spec = f"serial:{server.device_path}"
        else:
            server = TcpServer(device, 0).start()
            spec = f"serial:socket://127.0.0.1:{server.port}"
        closers.append(server.close)
        driver = make_driver(spec, RIG, options=SerialOptions(**wire))
    elif kind == "can":
        channel = unique_channel()
        server = CanFirmwareServer(device, "virtual", channel).start()
        closers.append(server.close)
        driver = make_driver(f"can:virtual:{channel}", RIG, options=CanOptions(**wire))
    else:
        raise ValueError(kind)
    link = driver.link
    assert isinstance(link, RetryingLink)
    link.taps.append(_recorder("serial" if kind.startswith("serial") else kind, sent, trace))
    driver.connect()
    rigged = Rigged(driver, device, sent, trace, server, closers)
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

"""The `--driver` option: `sim`, `sim:SCALE`, `sim:inf`, `serial:PORT`, `can:INTERFACE:CHANNEL`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from cts_core.rig import Rig

from .errors import InvalidDriverSpec
from .host import HostDriver
from .spec_help import DRIVER_HELP


@dataclass(frozen=True)
class DriverSpec:
    """A parsed `--driver` value."""

    kind: str  # "sim", "serial" or "can"
    time_scale: float = 1.0  # sim only; math.inf for sim:inf
    port: str = ""  # serial only
    interface: str = ""  # can only
    channel: str = ""  # can only


def parse_driver_spec(spec: str) -> DriverSpec:
    """Parse a `--driver` value; raises InvalidDriverSpec with what is wrong and what is allowed."""
    text = spec.strip()
    kind, _, rest = text.partition(":")
    if kind == "sim":
        if not rest:
            return DriverSpec("sim")
        if rest == "inf":
            return DriverSpec("sim", time_scale=math.inf)
        try:
            scale = float(rest)
        except ValueError:
            scale = math.nan
        if not (math.isfinite(scale) and scale > 0):
            raise InvalidDriverSpec(
                f"driver {spec!r}: the sim time scale must be a positive number or 'inf'"
            )
        return DriverSpec("sim", time_scale=scale)
    if kind == "serial":
        if not rest:
            raise InvalidDriverSpec(f"driver {spec!r}: give a port, e.g. serial:/dev/ttyUSB0")
        return DriverSpec("serial", port=rest)
    if kind == "can":
        interface, _, channel = rest.partition(":")
        if not interface:
            raise InvalidDriverSpec(
                f"driver {spec!r}: give can:INTERFACE:CHANNEL, e.g. can:socketcan:can0"
            )
        return DriverSpec("can", interface=interface, channel=channel)
    raise InvalidDriverSpec(f"driver {spec!r} is not one of: {DRIVER_HELP}")


def make_driver(spec: str | DriverSpec, rig: Rig, **options: object) -> HostDriver:
    """A driver for `spec`, not yet connected. `options` go to the backend's link."""
    parsed = parse_driver_spec(spec) if isinstance(spec, str) else spec
    if parsed.kind == "sim":
        from .sim.local import sim_link
        from .sim.model import SimParams

        # The simulated rig powers up where a real one is left: at the park position.
        options.setdefault("params", SimParams(initial_mm=rig.park_mm))
        return HostDriver(sim_link(rig, parsed.time_scale, **options), rig)  # type: ignore[arg-type]
    if parsed.kind == "serial":
        from .serial.link import SerialLink

        return HostDriver(SerialLink(parsed.port, **options), rig)  # type: ignore[arg-type]
    from .can.link import CanLink

    return HostDriver(CanLink(parsed.interface, parsed.channel or None, rig, **options), rig)  # type: ignore[arg-type]


def open_driver(spec: str | DriverSpec, rig: Rig, **options: object) -> HostDriver:
    """A connected driver for `spec` (handshake done); use it as a context manager."""
    driver = make_driver(spec, rig, **options)
    try:
        driver.connect()
    except BaseException:
        driver.close()
        raise
    return driver


if TYPE_CHECKING:  # mypy checks that the driver and every link fit the protocols used
    from .base import Driver
    from .can.link import CanLink
    from .link import Link
    from .serial.link import SerialLink
    from .sim.link import SimLink

    _DRIVER: type[Driver] = HostDriver
    _LINKS: tuple[type[Link], ...] = (SerialLink, CanLink, SimLink)

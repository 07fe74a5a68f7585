"""The `--driver` option: `sim`, `sim:SCALE`, `sim:inf`, `serial:PORT`, `can:INTERFACE:CHANNEL`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cts_core.rig import Rig

from .errors import InvalidDriverSpec
from .host import HostDriver
from .spec_help import DRIVER_HELP

if TYPE_CHECKING:
    from .sim.truth import SimTruth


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


def make_driver(
    spec: str | DriverSpec,
    rig: Rig,
    sim_truth: SimTruth | Path | None = None,
    **options: object,
) -> HostDriver:
    """A driver for `spec`, not yet connected. `options` go to the backend's link.

    `sim_truth` (`--sim-truth`: a truth, or its YAML file) makes a simulator differ from
    `rig` the way drivers/sim/truth.py describes; every command's simulator is built here,
    so that they all take it the same way. Raises InvalidDriverSpec for a truth given to
    another driver, or a truth file that does not load.
    """
    parsed = parse_driver_spec(spec) if isinstance(spec, str) else spec
    if sim_truth is not None and parsed.kind != "sim":
        raise InvalidDriverSpec(
            f"driver {parsed.kind!r}: --sim-truth is for the simulator only (--driver sim...)"
        )
    if parsed.kind == "sim":
        from .sim.local import sim_link
        from .sim.model import SimParams

        truth = _load_truth(sim_truth, rig) if isinstance(sim_truth, Path) else sim_truth
        # The simulated rig powers up where a real one is left: at the park position.
        options.setdefault("params", SimParams(initial_mm=rig.park_mm, truth=truth))
        return HostDriver(sim_link(rig, parsed.time_scale, **options), rig)  # type: ignore[arg-type]
    if parsed.kind == "serial":
        from .serial.link import SerialLink

        return HostDriver(SerialLink(parsed.port, **options), rig)  # type: ignore[arg-type]
    from .can.link import CanLink

    return HostDriver(CanLink(parsed.interface, parsed.channel or None, rig, **options), rig)  # type: ignore[arg-type]


def _load_truth(path: Path, rig: Rig) -> SimTruth:
    from schemas.source import SourceError

    from .sim.truth import load_truth

    try:
        return load_truth(path, rig)
    except (SourceError, ValueError, OSError) as exc:
        raise InvalidDriverSpec(f"--sim-truth {path}: {exc}") from None


def open_driver(
    spec: str | DriverSpec, rig: Rig, sim_truth: SimTruth | Path | None = None, **options: object
) -> HostDriver:
    """A connected driver for `spec` (handshake done); use it as a context manager."""
    driver = make_driver(spec, rig, sim_truth, **options)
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

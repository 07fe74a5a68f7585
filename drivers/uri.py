"""The `--driver` option: `sim`, `sim:SCALE`, `sim:inf`, `serial:PORT`, `can:INTERFACE:CHANNEL`.

The backends are one table, `BACKENDS` (as python-can's interfaces are): each
names how its spec is parsed, its typed options class (`drivers.options`) and
how its link is built. A backend's modules are imported only when it is built.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from cts_core.rig import Rig

from .errors import InvalidDriverSpec
from .host import HostDriver
from .options import BackendOptions, CanOptions, SerialOptions, SimOptions
from .spec_help import DRIVER_HELP

if TYPE_CHECKING:
    from .link import Link
    from .sim.truth import SimTruth


@dataclass(frozen=True)
class DriverSpec:
    """A parsed `--driver` value."""

    kind: str  # a key of BACKENDS: "sim", "serial" or "can"
    time_scale: float = 1.0  # sim only; math.inf for sim:inf
    port: str = ""  # serial only
    interface: str = ""  # can only
    channel: str = ""  # can only


Options = TypeVar("Options", SimOptions, SerialOptions, CanOptions)


@dataclass(frozen=True)
class Backend(Generic[Options]):
    """One `--driver` kind: how its text after `KIND:` parses, its options class, and its
    link (built from the spec, the rig, its options and the simulator's truth)."""

    parse: Callable[[str, str], DriverSpec]  # (the whole spec, the text after "KIND:")
    options: type[Options]
    link: Callable[[DriverSpec, Rig, Options, SimTruth | None], Link]


def _parse_sim(spec: str, rest: str) -> DriverSpec:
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


def _parse_serial(spec: str, rest: str) -> DriverSpec:
    if not rest:
        raise InvalidDriverSpec(f"driver {spec!r}: give a port, e.g. serial:/dev/ttyUSB0")
    return DriverSpec("serial", port=rest)


def _parse_can(spec: str, rest: str) -> DriverSpec:
    interface, _, channel = rest.partition(":")
    if not interface:
        raise InvalidDriverSpec(
            f"driver {spec!r}: give can:INTERFACE:CHANNEL, e.g. can:socketcan:can0"
        )
    return DriverSpec("can", interface=interface, channel=channel)


def _sim_link(spec: DriverSpec, rig: Rig, options: SimOptions, truth: SimTruth | None) -> Link:
    from .sim.local import sim_link
    from .sim.model import SimParams

    # The simulated rig powers up where a real one is left: at the park position.
    params = options.params or SimParams(initial_mm=rig.park_mm, truth=truth)
    return sim_link(rig, spec.time_scale, params, retries=options.retries)


def _serial_link(
    spec: DriverSpec, rig: Rig, options: SerialOptions, truth: SimTruth | None
) -> Link:
    from .serial.link import SerialLink

    return SerialLink(
        spec.port,
        baudrate=options.baudrate,
        reply_timeout_s=options.reply_timeout_s,
        retries=options.retries,
        heartbeat_period_s=options.heartbeat_period_s,
        write_timeout_s=options.write_timeout_s,
    )


def _can_link(spec: DriverSpec, rig: Rig, options: CanOptions, truth: SimTruth | None) -> Link:
    from .can.link import CanLink

    return CanLink(
        spec.interface,
        spec.channel or None,
        rig,
        reply_timeout_s=options.reply_timeout_s,
        retries=options.retries,
        heartbeat_period_s=options.heartbeat_period_s,
        **options.bus,
    )


BACKENDS: dict[str, Backend[Any]] = {
    "sim": Backend(_parse_sim, SimOptions, _sim_link),
    "serial": Backend(_parse_serial, SerialOptions, _serial_link),
    "can": Backend(_parse_can, CanOptions, _can_link),
}


def parse_driver_spec(spec: str) -> DriverSpec:
    """Parse a `--driver` value; raises InvalidDriverSpec with what is wrong and what is allowed."""
    text = spec.strip()
    kind, _, rest = text.partition(":")
    backend = BACKENDS.get(kind)
    if backend is None:
        raise InvalidDriverSpec(f"driver {spec!r} is not one of: {DRIVER_HELP}")
    return backend.parse(spec, rest)


def make_driver(
    spec: str | DriverSpec,
    rig: Rig,
    sim_truth: SimTruth | Path | None = None,
    options: BackendOptions | None = None,
) -> HostDriver:
    """A driver for `spec`, not yet connected, with its backend's `options` (its class's
    defaults when None; an options class of another backend is refused).

    `sim_truth` (`--sim-truth`: a truth, or its YAML file) makes a simulator differ from
    `rig` the way drivers/sim/truth.py describes; every command's simulator is built here,
    so that they all take it the same way. Raises InvalidDriverSpec for a truth given to
    another driver, or a truth file that does not load.
    """
    parsed = parse_driver_spec(spec) if isinstance(spec, str) else spec
    backend = BACKENDS[parsed.kind]
    if sim_truth is not None and parsed.kind != "sim":
        raise InvalidDriverSpec(
            f"driver {parsed.kind!r}: --sim-truth is for the simulator only (--driver sim...)"
        )
    chosen = backend.options() if options is None else options
    if not isinstance(chosen, backend.options):
        raise InvalidDriverSpec(
            f"driver {parsed.kind!r} takes {backend.options.__name__}, not {type(chosen).__name__}"
        )
    truth = _load_truth(sim_truth, rig) if isinstance(sim_truth, Path) else sim_truth
    return HostDriver(backend.link(parsed, rig, chosen, truth), rig, poll_s=chosen.poll_s)


def _load_truth(path: Path, rig: Rig) -> SimTruth:
    from schemas.source import SourceError

    from .sim.truth import load_truth

    try:
        return load_truth(path, rig)
    except (SourceError, ValueError, OSError) as exc:
        raise InvalidDriverSpec(f"--sim-truth {path}: {exc}") from None


def open_driver(
    spec: str | DriverSpec,
    rig: Rig,
    sim_truth: SimTruth | Path | None = None,
    options: BackendOptions | None = None,
) -> HostDriver:
    """A connected driver for `spec` (handshake done); use it as a context manager."""
    driver = make_driver(spec, rig, sim_truth, options)
    try:
        driver.connect()
    except BaseException:
        driver.close()
        raise
    return driver


if TYPE_CHECKING:  # mypy checks that the driver and every link fit the protocols used
    from .base import Driver
    from .can.link import CanLink
    from .serial.link import SerialLink
    from .sim.link import SimLink

    _DRIVER: type[Driver] = HostDriver
    _LINKS: tuple[type[Link], ...] = (SerialLink, CanLink, SimLink)

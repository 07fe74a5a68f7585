"""`cts status`, `cts home` and `cts firmware-sim`: the rig through a driver (the moves,
`cts jog` and `cts park`, are in `motion.py`)."""

from __future__ import annotations

import math
import signal
import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from campaign import output
from campaign.cli.common import open_rig
from campaign.cli.options import (
    DriverOption,
    JsonOption,
    ReportFormat,
    ReportFormatOption,
    RigOption,
    SimFirmwareOption,
    SimTruthOption,
    json_wanted,
)
from campaign.errors import InvalidInput, RunFailed

if TYPE_CHECKING:
    from campaign.runner import PoseMovers
    from cts_core.rig import Rig
    from drivers.base import Driver
    from drivers.status import Status


@contextmanager
def connected(
    spec: str,
    rig: Rig,
    sim_firmware: bool = False,
    sim_truth: Path | None = None,
    read_only: bool = False,
) -> Iterator[Driver]:
    """A connected driver for `--driver`; every driver failure becomes one stderr line.
    `read_only`: to look, never act (`cts status`), beside a campaign that controls it."""
    from drivers.errors import DriverError, InvalidDriverSpec
    from drivers.uri import make_driver, parse_driver_spec

    try:
        parsed = parse_driver_spec(spec)
    except InvalidDriverSpec as exc:
        raise InvalidInput(str(exc)) from None

    with ExitStack() as stack:
        if sim_firmware:
            from campaign.runner import in_process_can_firmware

            stack.enter_context(in_process_can_firmware(spec, rig))
        try:
            driver = make_driver(parsed, rig, sim_truth)
        except InvalidDriverSpec as exc:
            raise InvalidInput(str(exc)) from None
        stack.callback(driver.close)
        try:
            driver.connect(read_only=read_only)
            yield driver
        except DriverError as exc:
            raise RunFailed(f"{spec}: {exc}") from None


def _status_json(rig: Rig, st: Status, theta_deg: float | None) -> dict[str, object]:
    from cts_core.rig import AXIS_NAMES as names
    from drivers.status import steps_tuple

    pose = _pose(rig, st, theta_deg)
    return {
        "rig": rig.name,
        "state": st.state.name,
        "fault": st.fault.name,
        "fault_axis": st.fault_axis,
        **{f"{n}_steps": v for n, v in zip(names, steps_tuple(st.steps), strict=True)},
        **{f"{n}_mm": v for n, v in zip(names, st.steps_mm(rig), strict=True)},
        **{f"{n}_pot_counts": v for n, v in zip(names, st.pot_counts.as_tuple(), strict=True)},
        **{f"{n}_pot_mm": v for n, v in zip(names, st.pot_mm(rig), strict=True)},
        "switches_tripped": st.switches.tripped(),
        "last_seq": st.last_seq,
        # The model pose from the potentiometers, at the theta given (else 0, and it says so).
        "x_mm": None if pose is None else pose.x_mm,
        "y_mm": None if pose is None else pose.y_mm,
        "alpha_deg": None if pose is None else pose.alpha_deg,
        "theta_deg": 0.0 if theta_deg is None else theta_deg,
        "theta_assumed": theta_deg is None,
    }


def _pose(rig: Rig, st: Status, theta_deg: float | None) -> PoseMovers | None:
    from campaign.runner import measured_of

    return measured_of(rig, st.pot_mm(rig), 0.0 if theta_deg is None else theta_deg)


def print_status(
    title: str, rig: Rig, st: Status, as_json: bool, theta_deg: float | None = None
) -> None:
    """The status as a table (or JSON), with the model pose the potentiometers give."""
    from cts_core.rig import AXIS_NAMES
    from drivers.status import steps_tuple

    if as_json:
        output.print_json(_status_json(rig, st, theta_deg))
        return
    f = output.fmt
    rows = [("state", st.state.name, ""), ("fault", st.fault.name, st.fault_axis or "")]
    steps, pots = steps_tuple(st.steps), st.pot_counts.as_tuple()
    steps_mm, pot_mm = st.steps_mm(rig), st.pot_mm(rig)
    for i, n in enumerate(AXIS_NAMES):
        rows.append((f"{n} steps", str(steps[i]), f"= {f(steps_mm[i])} mm"))
        rows.append((f"{n} potentiometer", str(pots[i]), f"counts = {f(pot_mm[i])} mm"))
    rows.append(("switches tripped", ", ".join(st.switches.tripped()) or "none", ""))
    rows.append(("last acting command answered OK", str(st.last_seq), "seq (LAST)"))
    theta_note = "deg (given)" if theta_deg is not None else "deg (assumed: give --theta)"
    rows.append(("theta (sting tip)", f(theta_deg or 0.0, 2), theta_note))
    pose = _pose(rig, st, theta_deg)
    if pose is None:
        rows.append(("model pose", "none", "the potentiometers give no reachable pose"))
    else:
        rows.append(("model x (potentiometers)", f(pose.x_mm, 3), "mm"))
        rows.append(("model y (potentiometers)", f(pose.y_mm, 3), "mm"))
        rows.append(("model alpha (potentiometers)", f(pose.alpha_deg, 3), "deg"))
    output.print_table(output.key_value_table(f"{title} ({rig.name})", rows))


def status(
    theta: Annotated[
        float | None,
        typer.Option(
            "--theta",
            help="Sting tip angle mounted, deg, for the model pose (else 0, marked assumed).",
            show_default=False,
        ),
    ] = None,
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    sim_truth: SimTruthOption = None,
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Print the rig's status: state, step counts, potentiometers, model pose, switches."""
    as_json = json_wanted(as_json, fmt)
    if theta is not None and not math.isfinite(theta):
        raise InvalidInput("--theta must be finite")
    the_rig = open_rig(rig)
    with connected(driver, the_rig, sim_firmware, sim_truth, read_only=True) as drv:
        title = "Status"
        if drv.identity is not None and drv.identity.role == "OBSERVER":
            title = "Status (observer, read-only)"
            output.message(
                "cts: another host controls this rig (a campaign?): shown read-only, "
                "nothing sent but STATUS"
            )
        if drv.time_base.source == "rig":  # the in-process simulator: its own clock
            output.message(
                "cts: --driver sim is a fresh simulator in this process, powered up now at "
                "the park position: not a running campaign's (each process has its own; to "
                "watch a campaign, run it against `cts firmware-sim --tcp PORT`)"
            )
        print_status(title, the_rig, drv.status(), as_json, theta)


def home(
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    sim_truth: SimTruthOption = None,
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Reference the step counts on the potentiometers (nothing moves)."""
    as_json = json_wanted(as_json, fmt)
    from drivers.timeouts import HOME_TIMEOUT_S

    the_rig = open_rig(rig)
    with connected(driver, the_rig, sim_firmware, sim_truth) as drv:
        print_status("Referenced", the_rig, drv.home().wait(HOME_TIMEOUT_S), as_json)


def firmware_sim(
    serial: Annotated[
        bool, typer.Option("--serial", help="Serve on a pseudo-terminal; prints its path first.")
    ] = False,
    tcp: Annotated[
        int | None, typer.Option("--tcp", help="Serve on 127.0.0.1:PORT (socket:// URL).")
    ] = None,
    can_bus: Annotated[
        str | None, typer.Option("--can", help="Serve on python-can INTERFACE:CHANNEL.")
    ] = None,
    scale: Annotated[float, typer.Option("--scale", help="Rig clock speed-up.")] = 1.0,
    heartbeat_timeout_s: Annotated[
        float,
        typer.Option(
            "--heartbeat-timeout-s", help="Stop when the host is silent this long, s (0: never)."
        ),
    ] = 0.5,
    ideal: Annotated[
        bool,
        typer.Option(
            "--ideal",
            help="An ideal rig: no scatter, noise or drift, so every answer is reproducible.",
        ),
    ] = False,
    rig: RigOption = "ttp",
) -> None:
    """Run the simulated controller firmware until interrupted (Ctrl-C)."""
    if sum((serial, tcp is not None, can_bus is not None)) != 1:
        raise InvalidInput("give exactly one of --serial, --tcp PORT, --can INTERFACE:CHANNEL")
    if not (math.isfinite(scale) and scale > 0):
        raise InvalidInput("--scale must be a positive number")
    if not (math.isfinite(heartbeat_timeout_s) and heartbeat_timeout_s >= 0):
        raise InvalidInput("--heartbeat-timeout-s must be a number >= 0 (0: no watchdog)")
    if tcp is not None and not 0 <= tcp < 65536:
        raise InvalidInput(f"--tcp {tcp}: not a TCP port (0: any free one)")
    from drivers.errors import DriverError
    from drivers.sim.clock import ScaledClock
    from drivers.sim.device import PROTOCOL_VERSION
    from drivers.sim.local import ideal as ideal_params
    from drivers.sim.local import sim_device
    from drivers.sim.model import SimParams

    the_rig = open_rig(rig)
    params = SimParams(initial_mm=the_rig.park_mm)  # powered up where the rig is left
    device = sim_device(
        the_rig,
        ScaledClock(scale),
        ideal_params(params) if ideal else params,
        heartbeat_timeout_s=heartbeat_timeout_s or None,
    )
    try:
        server, where = _start_firmware(device, serial, tcp, can_bus)
    except (OSError, DriverError, ValueError, ImportError) as exc:
        raise RunFailed(f"cannot start the firmware simulator: {exc}") from None
    _interrupt_on_signals()
    sys.stdout.write(where + "\n")
    sys.stdout.flush()
    output.message(
        f"cts: firmware simulator (protocol {PROTOCOL_VERSION}) for rig '{the_rig.name}' "
        f"on {where}; Ctrl-C stops"
    )
    try:
        server.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()


def _interrupt_on_signals() -> None:
    """Ctrl-C and SIGTERM end the simulator cleanly, even when started in the background."""

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)


def _start_firmware(device: Any, serial: bool, tcp: int | None, can_bus: str | None) -> Any:
    if serial:
        from drivers.serial.servers import PtyServer

        pty = PtyServer(device).start()
        return pty, pty.device_path
    if tcp is not None:
        from drivers.serial.servers import TcpServer

        server = TcpServer(device, tcp).start()
        return server, f"socket://127.0.0.1:{server.port}"
    from drivers.can.firmware import CanFirmwareServer

    interface, _, channel = (can_bus or "").partition(":")
    if not interface:
        raise ValueError("--can needs INTERFACE:CHANNEL")
    can_server = CanFirmwareServer(device, interface, channel or None).start()
    return can_server, f"can:{interface}:{channel}"

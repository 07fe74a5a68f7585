"""`cts status`, `cts home`, `cts jog` and `cts firmware-sim`: the rig through a driver."""

from __future__ import annotations

import math
import signal
import sys
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from typing import TYPE_CHECKING, Annotated, Any

import typer

from campaign import output
from campaign.cli.common import open_rig
from campaign.cli.options import DriverOption, JsonOption, RigOption, SimFirmwareOption
from campaign.errors import InvalidInput, RunFailed, SafetyRefusal

if TYPE_CHECKING:
    from cts_core.kinematics import Movers3
    from cts_core.rig import Rig
    from drivers.host import HostDriver
    from drivers.status import Status


@contextmanager
def connected(spec: str, rig: Rig, sim_firmware: bool = False) -> Iterator[HostDriver]:
    """A connected driver for `--driver`; every driver failure becomes one stderr line."""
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
            driver = make_driver(parsed, rig)
        except InvalidDriverSpec as exc:
            raise InvalidInput(str(exc)) from None
        stack.callback(driver.close)
        try:
            driver.connect()
            yield driver
        except DriverError as exc:
            raise RunFailed(f"{spec}: {exc}") from None


def check_jog(rig: Rig, start_mm: Movers3, target_mm: Movers3, theta_deg: float) -> None:
    """The guard every operator move passes before anything is sent.

    The same gate as the campaign runner's: workspace limits, then the whole
    straight path from where the movers are, proven clear of the collision
    envelope (cts_core.gate). Raises SafetyRefusal naming the reason.
    """
    from cts_core.gate import check_move

    check = check_move(rig, start_mm, target_mm, theta_deg)
    if not check.ok:
        reason = check.reason.removeprefix("move target refused: ")
        raise SafetyRefusal(f"refused, nothing moved: {reason}")


def _status_json(rig: Rig, st: Status) -> dict[str, object]:
    from cts_core.rig import AXIS_NAMES as names

    steps = (int(st.steps.dx_steps), int(st.steps.dyf_steps), int(st.steps.dym_steps))
    pots = (st.pot_counts.dx, st.pot_counts.dyf, st.pot_counts.dym)
    return {
        "rig": rig.name,
        "state": st.state.name,
        "fault": st.fault.name,
        "fault_axis": st.fault_axis,
        **{f"{n}_steps": v for n, v in zip(names, steps, strict=True)},
        **{f"{n}_mm": v for n, v in zip(names, st.steps_mm(rig), strict=True)},
        **{f"{n}_pot_counts": v for n, v in zip(names, pots, strict=True)},
        **{f"{n}_pot_mm": v for n, v in zip(names, st.pot_mm(rig), strict=True)},
        "switches_tripped": st.switches.tripped(),
        "last_seq": st.last_seq,
    }


def _print_status(title: str, rig: Rig, st: Status, as_json: bool) -> None:
    from cts_core.rig import AXIS_NAMES

    d = _status_json(rig, st)
    if as_json:
        output.print_json(d)
        return
    f = output.fmt
    rows = [("state", str(d["state"]), ""), ("fault", str(d["fault"]), str(d["fault_axis"] or ""))]
    for n in AXIS_NAMES:
        rows.append((f"{n} steps", str(d[f"{n}_steps"]), f"= {f(d[f'{n}_mm'])} mm"))  # type: ignore[arg-type]
        rows.append(
            (f"{n} potentiometer", str(d[f"{n}_pot_counts"]), f"counts = {f(d[f'{n}_pot_mm'])} mm")  # type: ignore[arg-type]
        )
    rows.append(("switches tripped", ", ".join(st.switches.tripped()) or "none", ""))
    rows.append(("last acting command answered OK", str(st.last_seq), "seq (LAST)"))
    output.stdout.print(output.key_value_table(f"{title} ({rig.name})", rows))


def status(
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    as_json: JsonOption = False,
) -> None:
    """Print the rig's status: state, step counts, potentiometers, switches, fault."""
    the_rig = open_rig(rig)
    with connected(driver, the_rig, sim_firmware) as drv:
        _print_status("Status", the_rig, drv.status(), as_json)


def home(
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    as_json: JsonOption = False,
) -> None:
    """Reference the step counts on the potentiometers (nothing moves)."""
    from drivers.timeouts import HOME_TIMEOUT_S

    the_rig = open_rig(rig)
    with connected(driver, the_rig, sim_firmware) as drv:
        _print_status("Referenced", the_rig, drv.home().wait(HOME_TIMEOUT_S), as_json)


def jog(
    dx: Annotated[float, typer.Option("--dx", help="Relative X mover move, mm.")] = 0.0,
    dyf: Annotated[float, typer.Option("--dyf", help="Relative fixed Y mover move, mm.")] = 0.0,
    dym: Annotated[float, typer.Option("--dym", help="Relative mobile Y mover move, mm.")] = 0.0,
    theta: Annotated[
        float, typer.Option("--theta", help="Sting tip angle mounted, deg (for the checks).")
    ] = 0.0,
    reference: Annotated[
        bool, typer.Option("--home", help="Reference on the potentiometers first if needed.")
    ] = False,
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    as_json: JsonOption = False,
) -> None:
    """Move the movers by a relative amount, checked against the rig's limits first."""
    from cts_core.motion import move_time_one_s
    from cts_core.steps import movers_to_steps
    from drivers.timeouts import HOME_TIMEOUT_S, move_timeout_s

    deltas = (dx, dyf, dym)
    if not all(math.isfinite(v) for v in deltas):
        raise InvalidInput("refused, nothing moved: --dx, --dyf and --dym must be finite")
    the_rig = open_rig(rig)
    with connected(driver, the_rig, sim_firmware) as drv:
        current = drv.status()
        if reference and current.state.name == "UNREFERENCED":
            current = drv.home().wait(HOME_TIMEOUT_S)
        if current.state.name == "UNREFERENCED":
            raise RunFailed("the movers are not referenced: run `cts home` or add --home")
        start_mm = current.steps_mm(the_rig)
        target_mm = (start_mm[0] + dx, start_mm[1] + dyf, start_mm[2] + dym)
        check_jog(the_rig, start_mm, target_mm, theta)
        target = movers_to_steps(target_mm, the_rig.steps_per_mm)
        duration_s = move_time_one_s(deltas, the_rig.speed_limits_mm_s, the_rig.accel_limits_mm_s2)
        final = drv.move_to(target).wait(timeout_s=move_timeout_s(duration_s))
        _print_status("Jogged", the_rig, final, as_json)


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
        float, typer.Option("--heartbeat-timeout-s", help="Stop when the host is silent, s.")
    ] = 0.5,
    rig: RigOption = "ttp",
) -> None:
    """Run the simulated controller firmware until interrupted (Ctrl-C)."""
    if sum((serial, tcp is not None, can_bus is not None)) != 1:
        raise InvalidInput("give exactly one of --serial, --tcp PORT, --can INTERFACE:CHANNEL")
    if not (math.isfinite(scale) and scale > 0):
        raise InvalidInput("--scale must be a positive number")
    if not (math.isfinite(heartbeat_timeout_s) and heartbeat_timeout_s > 0):
        raise InvalidInput("--heartbeat-timeout-s must be a positive number")
    if tcp is not None and not 0 < tcp < 65536:
        raise InvalidInput(f"--tcp {tcp}: not a TCP port")
    from drivers.errors import DriverError
    from drivers.sim.clock import ScaledClock
    from drivers.sim.device import PROTOCOL_VERSION
    from drivers.sim.local import sim_device
    from drivers.sim.model import SimParams

    the_rig = open_rig(rig)
    device = sim_device(
        the_rig,
        ScaledClock(scale),
        SimParams(initial_mm=the_rig.park_mm),
        heartbeat_timeout_s=heartbeat_timeout_s,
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

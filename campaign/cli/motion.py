"""`cts jog` and `cts park`: the operator's own moves, each path-checked before anything is
sent and watched on the same live line as a campaign's legs."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from campaign import output
from campaign.cli.common import open_rig
from campaign.cli.hardware import connected, print_status
from campaign.cli.options import (
    DriverOption,
    JsonOption,
    RigOption,
    SimFirmwareOption,
    SimTruthOption,
)
from campaign.errors import InvalidInput, RunFailed, SafetyRefusal

if TYPE_CHECKING:
    from campaign.runner import Motion
    from cts_core.kinematics import Movers3
    from cts_core.rig import Rig
    from drivers.base import Driver
    from drivers.status import Status

# Where no --theta is given, a park move is proven clear at the ends of the rig's theta
# range and at every whole degree between (the park is chosen clear at every theta).
_PARK_THETA_STEP_DEG = 1.0

ThetaRequired = Annotated[
    float,
    typer.Option(
        "--theta",
        help="Sting tip angle mounted, deg: the collision check depends on it (required).",
        show_default=False,
    ),
]
HomeOption = Annotated[
    bool, typer.Option("--home", help="Reference on the potentiometers first if needed.")
]


def check_path(rig: Rig, start_mm: Movers3, target_mm: Movers3, thetas_deg: list[float]) -> None:
    """The guard every operator move passes before anything is sent.

    The same gate as the campaign runner's: workspace limits, then the whole
    straight path from where the movers are, proven clear of the collision
    envelope (cts_core.gate), at every theta given. Raises SafetyRefusal.
    """
    from cts_core.gate import check_move

    for theta in thetas_deg:
        check = check_move(rig, start_mm, target_mm, theta)
        if not check.ok:
            reason = check.reason.removeprefix("move target refused: ")
            raise SafetyRefusal(f"refused, nothing moved: {reason} (theta {theta:g} deg)")


def _referenced(drv: Driver, reference: bool) -> Status:
    from drivers.timeouts import HOME_TIMEOUT_S

    current = drv.status()
    if reference and current.state.name == "UNREFERENCED":
        current = drv.home().wait(HOME_TIMEOUT_S)
    if current.state.name == "UNREFERENCED":
        raise RunFailed("the movers are not referenced: run `cts home` or add --home")
    return current


def _move(drv: Driver, rig: Rig, target_mm: Movers3, motion: Motion) -> Status:
    """Send the move and show the live line until the movers are still."""
    from rich.live import Live
    from rich.text import Text

    from campaign.runner import progress_line
    from cts_core.steps import movers_to_steps
    from drivers.timeouts import move_timeout_s

    operation = drv.move_to(movers_to_steps(target_mm, rig.steps_per_mm))
    console = output.stderr
    start_s = drv.now_s()
    limit_s = move_timeout_s(motion.planned_s)
    with Live(Text(""), console=console, transient=True, refresh_per_second=10) as live:
        while not operation.done():
            if drv.now_s() - start_s > limit_s:
                return operation.wait(timeout_s=0.0)  # stops the movers and raises
            if console.is_terminal:
                pot = drv.status().pot_mm(rig)
                live.update(
                    Text(progress_line(rig, motion, pot, drv.now_s() - start_s, drv.time_base))
                )
            drv.sleep(drv.poll_s)
    return operation.wait(timeout_s=limit_s)


def jog(
    theta: ThetaRequired,
    dx: Annotated[float, typer.Option("--dx", help="Relative X mover move, mm.")] = 0.0,
    dyf: Annotated[float, typer.Option("--dyf", help="Relative fixed Y mover move, mm.")] = 0.0,
    dym: Annotated[float, typer.Option("--dym", help="Relative mobile Y mover move, mm.")] = 0.0,
    reference: HomeOption = False,
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    sim_truth: SimTruthOption = None,
    as_json: JsonOption = False,
) -> None:
    """Move the movers by a relative amount along a path checked at the mounted theta."""
    if not all(math.isfinite(v) for v in (dx, dyf, dym, theta)):
        raise InvalidInput("refused, nothing moved: --dx, --dyf, --dym and --theta must be finite")

    def by_the_amount(start_mm: Movers3) -> Movers3:
        return (start_mm[0] + dx, start_mm[1] + dyf, start_mm[2] + dym)

    _checked_move(
        OperatorMove("jog", "Jogged", by_the_amount, [theta], theta),
        driver,
        open_rig(rig),
        sim_firmware,
        reference,
        as_json,
        sim_truth,
    )


def park(
    theta: Annotated[
        float | None,
        typer.Option(
            "--theta",
            help="Sting tip angle mounted, deg. Without it the path is proven clear at "
            "every theta the rig can mount.",
            show_default=False,
        ),
    ] = None,
    reference: HomeOption = False,
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    sim_firmware: SimFirmwareOption = False,
    sim_truth: SimTruthOption = None,
    as_json: JsonOption = False,
) -> None:
    """Move to the rig's park position along a checked straight path, with progress."""
    if theta is not None and not math.isfinite(theta):
        raise InvalidInput("refused, nothing moved: --theta must be finite")
    the_rig = open_rig(rig)
    thetas = [theta] if theta is not None else _every_theta(the_rig)
    move = OperatorMove("park", "Parked", lambda _start: the_rig.park_mm, thetas, theta)
    _checked_move(move, driver, the_rig, sim_firmware, reference, as_json, sim_truth)
    if theta is None:
        output.message(
            f"cts: the path to park was proven clear at every theta from {thetas[0]:g} to "
            f"{thetas[-1]:g} deg ({_PARK_THETA_STEP_DEG:g}-degree steps and both ends)"
        )


@dataclass(frozen=True)
class OperatorMove:
    """A move an operator asks for by hand: where to, and at which thetas to prove it."""

    what: str  # the live line's name for it
    title: str  # the status table's, after it
    target_of: Callable[[Movers3], Movers3]  # from where the movers are
    thetas_deg: list[float]  # the path must be clear at every one
    theta_deg: float | None  # the theta given, for the pose shown (None: not given)


def _checked_move(
    move: OperatorMove,
    spec: str,
    rig: Rig,
    sim_firmware: bool,
    reference: bool,
    as_json: bool,
    sim_truth: Path | None = None,
) -> None:
    from campaign.runner import Motion
    from cts_core.motion import move_time_one_s

    with connected(spec, rig, sim_firmware, sim_truth) as drv:
        start_mm = _referenced(drv, reference).steps_mm(rig)
        target_mm = move.target_of(start_mm)
        check_path(rig, start_mm, target_mm, move.thetas_deg)
        deltas = (
            target_mm[0] - start_mm[0],
            target_mm[1] - start_mm[1],
            target_mm[2] - start_mm[2],
        )
        planned_s = move_time_one_s(deltas, rig.speed_limits_mm_s, rig.accel_limits_mm_s2)
        shown = move.thetas_deg[0] if move.theta_deg is None else move.theta_deg
        final = _move(drv, rig, target_mm, Motion(move.what, target_mm, shown, planned_s))
        print_status(move.title, rig, final, as_json, move.theta_deg)


def _every_theta(rig: Rig) -> list[float]:
    low, high = rig.theta_deg.min, rig.theta_deg.max
    inner = range(math.floor(low) + 1, math.ceil(high))
    return [low, *(float(t) for t in inner if low < t < high), high]

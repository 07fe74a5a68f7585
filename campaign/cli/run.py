"""`cts run` and `cts demo`: walk the rig through a run matrix, logging everything."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from campaign.cli.options import (
    APPROACH_DIRECTION,
    ApproachChoice,
    ApproachOption,
    DriverOption,
    MatrixRigOption,
    OrderChoice,
    SimFirmwareOption,
)


def run(
    matrix: Annotated[Path, typer.Argument(help="Run-matrix YAML file.", show_default=False)],
    rig: MatrixRigOption = None,
    driver: DriverOption = "sim",
    log: Annotated[
        Path | None, typer.Option("--log", help="MCAP log to write (never overwritten).")
    ] = None,
    operator: Annotated[
        str | None, typer.Option("--operator", help="Operator name for the log.")
    ] = None,
    yes: Annotated[
        bool,
        typer.Option("--yes", help="Accept every point automatically (simulation, scripted runs)."),
    ] = False,
    resume: Annotated[
        Path | None, typer.Option("--resume", help="Continue the campaign of this earlier log.")
    ] = None,
    skip_unsafe: Annotated[
        bool,
        typer.Option(
            "--skip-unsafe", help="Log refused points as skipped instead of refusing to start."
        ),
    ] = False,
    order: Annotated[
        OrderChoice, typer.Option("--order", help="Point order within each run.")
    ] = OrderChoice.as_written,
    sample_hz: Annotated[
        float, typer.Option("--sample-hz", min=1.0, max=1000.0, help="Potentiometer sampling rate.")
    ] = 50.0,
    approach: ApproachOption = ApproachChoice.positive,
    sim_firmware: SimFirmwareOption = False,
    live: Annotated[
        str | None,
        typer.Option(
            "--live",
            metavar="[HOST:]PORT",
            help="Serve the log's channels to Foxglove while the campaign runs (read-only; "
            "127.0.0.1 unless a host is given).",
        ),
    ] = None,
) -> None:
    """Walk the CTS through a run matrix, point by point, operator in control."""
    import getpass

    from campaign.planning import Approach
    from campaign.runner import (
        AutoOperator,
        Operator,
        RunOptions,
        RunRequest,
        TerminalOperator,
        run_campaign,
    )

    name = operator or getpass.getuser()
    who: Operator = AutoOperator() if yes else TerminalOperator(name)
    options = RunOptions(sample_hz=sample_hz, approach=Approach(APPROACH_DIRECTION[approach]))
    run_campaign(
        RunRequest(
            matrix,
            rig,
            driver,
            log,
            who,
            yes,
            resume,
            skip_unsafe,
            order.value,
            options,
            sim_firmware,
            live,
        )
    )


def demo(
    driver: DriverOption = "sim:20",
    log: Annotated[Path | None, typer.Option("--log", help="MCAP log to write.")] = None,
) -> None:
    """A short campaign on the built-in simulator, accepted automatically (--yes)."""
    from campaign.runner import DEMO_MATRIX, AutoOperator, RunRequest, run_campaign

    run_campaign(RunRequest(DEMO_MATRIX, None, driver, log, AutoOperator(), yes=True))

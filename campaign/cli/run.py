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
    MatrixArg,
    MatrixRigOption,
    OrderChoice,
    SimFirmwareOption,
    SimTruthOption,
)


def run(
    matrix: MatrixArg,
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
        typer.Option(
            "--yes",
            help="Accept every point automatically (simulation, scripted runs; a serial or "
            "CAN rig also needs --yes-on-real-hardware).",
        ),
    ] = False,
    resume: Annotated[
        Path | None, typer.Option("--resume", help="Continue the campaign of this earlier log.")
    ] = None,
    redo_skipped: Annotated[
        bool,
        typer.Option("--redo-skipped", help="With --resume: run the points skipped before again."),
    ] = False,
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
    yes_on_real_hardware: Annotated[
        bool,
        typer.Option(
            "--yes-on-real-hardware",
            help="Let --yes drive a serial or CAN rig with nobody deciding at the terminal "
            "(refused without it). It still never resets a fault or an e-stop and never "
            "homes: a person does that first.",
        ),
    ] = False,
    sim_truth: SimTruthOption = None,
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
        simulated_driver,
    )

    name = operator or getpass.getuser()
    # Only on a simulator may --yes reset and home the rig (nobody is at risk there).
    robot = AutoOperator(name=name, simulator=simulated_driver(driver, sim_firmware))
    who: Operator = robot if yes else TerminalOperator(name)
    options = RunOptions(sample_hz=sample_hz, approach=Approach(APPROACH_DIRECTION[approach]))
    run_campaign(
        RunRequest(
            matrix=matrix,
            rig=rig,
            driver=driver,
            log=log,
            operator=who,
            yes=yes,
            resume=resume,
            skip_unsafe=skip_unsafe,
            order=order.value,
            options=options,
            sim_firmware=sim_firmware,
            yes_on_real_hardware=yes_on_real_hardware,
            sim_truth=sim_truth,
            live=live,
            redo_skipped=redo_skipped,
        )
    )


def demo(
    driver: DriverOption = "sim:20",
    log: Annotated[Path | None, typer.Option("--log", help="MCAP log to write.")] = None,
    trajectory: Annotated[
        bool,
        typer.Option(
            "--trajectory",
            help="Fly a captive trajectory instead, the store's loads from a simulated DAQ.",
        ),
    ] = False,
) -> None:
    """A short campaign on the built-in simulator, accepted automatically (--yes)."""
    from campaign.errors import InvalidInput
    from campaign.runner import (
        DEMO_MATRIX,
        AutoOperator,
        RunRequest,
        run_campaign,
        simulated_driver,
    )

    if not simulated_driver(driver):
        raise InvalidInput(
            f"cts demo runs on the simulator only (--driver sim, sim:SCALE or sim:inf), not "
            f"{driver}; on a real rig use cts run"
        )
    if trajectory:
        _trajectory_demo(driver, log)
        return
    operator = AutoOperator(simulator=True)
    request = RunRequest(
        matrix=DEMO_MATRIX, rig=None, driver=driver, log=log, operator=operator, yes=True
    )
    run_campaign(request)


def _trajectory_demo(driver: str, log: Path | None) -> None:
    """The trajectory demo's matrix, its DAQ address that of a simulated DAQ served here,
    written to a scratch folder (the log attaches it) and run."""
    import tempfile

    from campaign.daq import serve_tcp
    from campaign.runner import (
        TRAJECTORY_DEMO_DAQ,
        TRAJECTORY_DEMO_MATRIX,
        AutoOperator,
        RunRequest,
        run_campaign,
    )

    server, where = serve_tcp()
    try:
        with tempfile.TemporaryDirectory(prefix="cts-demo-") as folder:
            matrix = Path(folder) / TRAJECTORY_DEMO_MATRIX.name
            text = TRAJECTORY_DEMO_MATRIX.read_text().replace(TRAJECTORY_DEMO_DAQ, where)
            matrix.write_text(text)
            operator = AutoOperator(simulator=True)
            request = RunRequest(
                matrix=matrix, rig=None, driver=driver, log=log, operator=operator, yes=True
            )
            run_campaign(request)
    finally:
        server.shutdown()
        server.server_close()

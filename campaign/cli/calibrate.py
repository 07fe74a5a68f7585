"""`cts calibrate pots|geometry|plan-geometry`: measure what the rig file only assumes.

The procedure, the plots and how to read the reports: docs/calibration.md.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from campaign import output
from campaign.cli.options import (
    DriverOption,
    JsonOption,
    ReportFormat,
    ReportFormatOption,
    RigOption,
    json_wanted,
)
from campaign.errors import InvalidInput

if TYPE_CHECKING:
    from campaign.calibration import Reference


class AxisChoice(StrEnum):
    # The mover names of cts_core.kinematics.AXIS_NAMES, written out: importing it would
    # load numpy with every command (a test holds the two equal).
    dx = "dx"
    dyf = "dyf"
    dym = "dym"
    all = "all"


class CriterionChoice(StrEnum):
    I = "I"  # noqa: E741 (the design criterion's name)
    D = "D"


OutOption = Annotated[
    Path | None, typer.Option("--out", help="Write the calibrated rig file here.")
]


def pots(
    driver: DriverOption = "sim",
    rig: RigOption = "ttp",
    axis: Annotated[AxisChoice, typer.Option("--axis", help="The axis to sweep.")] = AxisChoice.all,
    points: Annotated[
        int, typer.Option("--points", help="Positions per direction (the INL table's knots).")
    ] = 61,
    samples: Annotated[int, typer.Option("--samples", help="Samples at each position.")] = 20,
    settle_s: Annotated[
        float, typer.Option("--settle-s", help="Settling before sampling, s.")
    ] = 0.5,
    theta: Annotated[float, typer.Option("--theta", help="Sting tip mounted, deg.")] = 0.0,
    end_margin_mm: Annotated[
        float, typer.Option("--end-margin-mm", help="Kept clear of each stroke end, mm.")
    ] = 5.0,
    max_rms_mm: Annotated[
        float, typer.Option("--max-rms-mm", help="Refuse a fit whose residual RMS is above.")
    ] = 0.2,
    out: OutOption = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Residuals PNG.")] = None,
    log: Annotated[Path | None, typer.Option("--log", help="The procedure's MCAP log.")] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Write the rig file even if a fit is refused; replace an existing --out or plot.",
        ),
    ] = False,
    sim_truth: Annotated[
        Path | None,
        typer.Option("--sim-truth", help="Simulator only: how the simulated rig really is (YAML)."),
    ] = None,
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Calibrate the potentiometers and measure the backlash against the step counts."""
    as_json = json_wanted(as_json, fmt)
    from campaign.calibration import PotsRequest, calibrate_pots, report_rows
    from campaign.cli.common import open_rig
    from cts_core.kinematics import AXIS_NAMES

    the_rig = open_rig(rig)
    truth = None
    if sim_truth is not None:
        from drivers.sim.truth import load_truth
        from schemas.source import SourceError

        try:
            truth = load_truth(sim_truth, the_rig)
        except (SourceError, ValueError, OSError) as exc:
            raise InvalidInput(f"{sim_truth}: {exc}") from None
    request = PotsRequest(
        rig=rig,
        driver=driver,
        axes=AXIS_NAMES if axis is AxisChoice.all else (axis.value,),
        points=points,
        samples=samples,
        settle_s=settle_s,
        theta_deg=theta,
        end_margin_mm=end_margin_mm,
        max_rms_mm=max_rms_mm,
        force=force,
        out=out,
        plot=plot,
        log=log,
        truth=truth,
    )
    from campaign.log import log_command

    with log_command("cts calibrate pots"):  # no signal tears its log; the first one stops it
        result = calibrate_pots(request)
    if as_json:
        output.print_json(
            {
                "axes": {
                    s.axis: {
                        "clear_mm": list(s.clear_mm),
                        "accepted": s.accepted,
                        "problems": s.problems,
                        **(
                            {}
                            if s.fit is None
                            else {
                                "counts_at_zero": s.fit.counts_at_zero,
                                "counts_per_mm": s.fit.counts_per_mm,
                                "backlash_mm": s.fit.backlash_mm,
                                "inl_max_mm": s.fit.inl_max_mm,
                                "inl_rms_mm": s.fit.inl_rms_mm,
                                "noise_counts": s.fit.noise_counts,
                                "linearity": None
                                if s.linearity is None
                                else {
                                    "knots": len(s.linearity.counts),
                                    "range_counts": list(s.linearity.range_counts),
                                    "residual_counts": s.linearity.residual_counts,
                                    "uncorrected_counts": s.linearity.uncorrected_counts,
                                },
                            }
                        ),
                    }
                    for s in result.sweeps
                },
                "rig_file": None if result.written is None else str(result.written),
                "plot": None if result.plot is None else str(result.plot),
                "log": str(result.log),
            }
        )
    else:
        for sweep in result.sweeps:
            title = f"Potentiometer {sweep.axis} on rig '{the_rig.name}'"
            output.print_table(output.key_value_table(title, report_rows(sweep, the_rig)))
    written = f"rig file {result.written}, " if result.written else "no rig file (no --out), "
    output.message(f"cts: {written}plot {result.plot}, log {result.log}")


class FrameChoice(StrEnum):
    instrument = "instrument"
    model = "model"


def geometry(
    measurements: Annotated[
        list[Path],
        typer.Argument(
            help="The instrument's readings: campaign logs (LOG.mcap, the `instrument` step) "
            "or CSVs (dx_mm,dyf_mm,dym_mm,theta_deg,x_mm,y_mm,alpha_deg).",
            metavar="LOG.mcap|CSV",
        ),
    ],
    rig: RigOption = "ttp",
    out: OutOption = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Residuals PNG.")] = None,
    sigma_mm: Annotated[
        float, typer.Option("--sigma-mm", help="The instrument's position noise, mm.")
    ] = 0.02,
    sigma_deg: Annotated[
        float, typer.Option("--sigma-deg", help="The instrument's angle noise, deg.")
    ] = 0.005,
    frame: Annotated[
        FrameChoice,
        typer.Option(
            "--frame",
            help="instrument: it reads in a frame of its own, fitted too; model: it reads in "
            "the model frame (then the movers' zeros are measured too).",
        ),
    ] = FrameChoice.instrument,
    reference: Annotated[
        list[str] | None,
        typer.Option(
            "--reference",
            help="A mark the instrument read, X_INSTR,Y_INSTR=X_MODEL,Y_MODEL (mm; "
            "repeatable): ties its frame's offset, so that the movers' zeros are measured.",
        ),
    ] = None,
    reference_sigma_mm: Annotated[
        float | None,
        typer.Option("--reference-sigma-mm", help="A mark's reading sigma, mm (--sigma-mm)."),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Replace an existing --out or plot.")
    ] = False,
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Fit the rig's kinematic geometry to externally measured poses."""
    as_json = json_wanted(as_json, fmt)
    from campaign.calibration import (
        GeometryRefused,
        GeometryRequest,
        calibrate_geometry,
        geometry_report,
    )

    if not (sigma_mm > 0 and sigma_deg > 0):
        raise InvalidInput("--sigma-mm and --sigma-deg must be positive")
    if reference_sigma_mm is not None and not reference_sigma_mm > 0:
        raise InvalidInput("--reference-sigma-mm must be positive")
    request = GeometryRequest(
        measurements,
        rig,
        out,
        plot,
        (sigma_mm, sigma_mm, sigma_deg),
        frame.value,
        force,
        [_reference(text) for text in reference or []],
        reference_sigma_mm,
    )
    try:
        result = calibrate_geometry(request)
    except GeometryRefused as refused:  # the report first: it shows what the data could not
        if not as_json:
            table = geometry_report(refused.result)
            output.print_table(output.key_value_table("Geometry fit (REFUSED)", table))
        raise
    fit = result.fit
    names = fit.names
    if as_json:
        output.print_json(
            {
                "frame": result.frame,
                "rank": fit.identifiability.rank,
                "held": [names[k] for k in fit.identifiability.held],
                "not_identifiable": fit.identifiability.describe(names),
                "params": {n: float(v) for n, v in zip(names, fit.params, strict=True)},
                "standard_error": {
                    n: (None if v != v else float(v))
                    for n, v in zip(names, fit.standard_error, strict=True)
                },
                "points": result.points,
                "distinct_poses": fit.distinct,
                "data_rms_before": list(result.data_rms_before),
                "data_rms_after": list(result.data_rms_after),
                "origin_measured": fit.origin_measured,
                "workspace_change": list(result.workspace_change),
                "workspace_sigma": list(result.workspace_sigma),
                "rig_file": None if result.written is None else str(result.written),
                "plot": str(result.plot),
            }
        )
    else:
        output.print_table(output.key_value_table("Geometry fit", geometry_report(result)))
    for hint in result.hints:
        output.message(f"cts: {hint}")
    written = f"rig file {result.written}, " if result.written else "no rig file (no --out), "
    output.message(f"cts: {written}plot {result.plot}")


def _reference(text: str) -> Reference:
    from campaign.calibration import Reference
    from campaign.cli.options import parse_point_mm

    seen, sep, model = text.partition("=")
    if not sep:
        raise InvalidInput(
            f"--reference {text!r}: give X_INSTR,Y_INSTR=X_MODEL,Y_MODEL (mm), e.g. "
            "500.0123,-199.9874=0,0"
        )
    return Reference(parse_point_mm(seen, "--reference"), parse_point_mm(model, "--reference"))


def plan_geometry(
    rig: RigOption = "ttp",
    count: Annotated[int, typer.Option("--count", help="Poses to measure.")] = 30,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the run matrix here (else stdout).")
    ] = None,
    criterion: Annotated[
        CriterionChoice,
        typer.Option("--criterion", help="I: least pose variance over the workspace; D: det."),
    ] = CriterionChoice.I,
    instrument: Annotated[
        str | None,
        typer.Option(
            "--instrument",
            help="The instrument step's program, a command line (e.g. 'cts instrument-sim').",
        ),
    ] = None,
    instrument_tcp: Annotated[
        str | None, typer.Option("--instrument-tcp", help="... or its TCP service, HOST:PORT.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --out.")] = False,
) -> None:
    """Propose the mover positions to measure for `cts calibrate geometry` (a run matrix)."""
    import shlex

    from campaign.calibration import PlanRequest, plan_geometry, print_plan

    if count < 1:
        raise InvalidInput("--count must be positive")
    if instrument is not None and instrument_tcp is not None:
        raise InvalidInput("give --instrument or --instrument-tcp, not both")
    try:
        command = None if instrument is None else shlex.split(instrument)
    except ValueError as exc:
        raise InvalidInput(f"--instrument: {exc}") from None
    if command == []:
        raise InvalidInput("--instrument: an empty command line")
    request = PlanRequest(
        rig=rig,
        count=count,
        out=out,
        criterion=criterion.value,
        instrument=command,
        instrument_tcp=instrument_tcp,
        force=force,
    )
    result = plan_geometry(request)
    if out is None:
        output.stdout.print(result.matrix_text, end="", markup=False, highlight=False)
    print_plan(result)

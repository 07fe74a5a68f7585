"""The options several commands share, as Typer annotations (nothing heavy is imported here)."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

# The grammar of `--driver` is drivers.uri's; its help text lives there too, in a module
# that imports nothing, so that `cts --help` does not load the drivers.
from drivers.spec_help import DRIVER_HELP


class Format(StrEnum):
    """`--format` where the output is a table of rows (plan, analyze)."""

    table = "table"
    csv = "csv"
    json = "json"


class ReportFormat(StrEnum):
    """`--format` where the output is one report (ik, fk, status, home, calibrate, validate)."""

    table = "table"
    json = "json"


class OrderChoice(StrEnum):
    as_written = "as-written"
    shortest = "shortest"


class ApproachChoice(StrEnum):
    positive = "positive"
    negative = "negative"
    off = "off"


APPROACH_DIRECTION = {
    ApproachChoice.positive: 1,
    ApproachChoice.negative: -1,
    ApproachChoice.off: 0,
}


def parse_point_mm(text: str, what: str) -> tuple[float, float]:
    """ "X,Y" in mm (an option's value); InvalidInput, exit 2, naming `what`, otherwise."""
    import math

    from campaign.errors import InvalidInput

    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = (float(p) for p in parts)
    except ValueError:
        raise InvalidInput(f"{what} {text!r}: give X,Y in mm, e.g. 500.12,-199.87") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InvalidInput(f"{what} {text!r}: finite numbers, mm")
    return x, y


RigOption = Annotated[
    str, typer.Option("--rig", help="Built-in rig name or path to a rig YAML file.")
]
# One convention for machine-readable output on every command that has it: `--format json`,
# and `--json` for the same (the older spelling of ik, fk, status and calibrate).
JsonOption = Annotated[
    bool, typer.Option("--json", help="One JSON document on stdout (the same as --format json).")
]
ReportFormatOption = Annotated[
    ReportFormat,
    typer.Option("--format", help="table for people, json for tools (--json is the same)."),
]
TableFormatOption = Annotated[
    Format,
    typer.Option(
        "--format", help="table for people; csv or json for tools (--json is --format json)."
    ),
]


def json_wanted(as_json: bool, fmt: Format | ReportFormat) -> bool:
    """Whether `--json` or `--format json` was given."""
    return as_json or fmt.value == "json"


def chosen_format(as_json: bool, fmt: Format) -> Format:
    """The format of a table command: `--json` is `--format json`."""
    return Format.json if as_json else fmt


MatrixArg = Annotated[
    Path,
    typer.Argument(help="Run-matrix YAML file.", show_default=False, metavar="MATRIX.yaml"),
]
MatrixRigOption = Annotated[
    str | None,
    typer.Option("--rig", help="Rig name or file; default: the matrix's own rig, else ttp."),
]
OrderOption = Annotated[
    OrderChoice,
    typer.Option(
        "--order",
        help="as-written keeps the approach order; shortest reorders points within each run "
        "to cut move time.",
    ),
]
ApproachOption = Annotated[
    ApproachChoice,
    typer.Option(
        "--approach",
        help="Backlash compensation: every mover finally approaches its target moving "
        "positive or negative; off moves straight.",
    ),
]
DriverOption = Annotated[str, typer.Option("--driver", help=DRIVER_HELP)]
SimTruthOption = Annotated[
    Path | None,
    typer.Option(
        "--sim-truth",
        help="Simulator only: how the simulated rig really is, a YAML file (docs/calibration.md).",
        show_default=False,
    ),
]
SimFirmwareOption = Annotated[
    bool,
    typer.Option(
        "--sim-firmware",
        help="With --driver can:virtual:CHANNEL: run the CAN firmware simulator in this process.",
    ),
]

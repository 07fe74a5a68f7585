"""`cts validate`, `cts plan` and `cts schema`: run matrices before any hardware."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from cts_core.errors import CtsCoreError
from schemas.matrix_schema import run_matrix_schema
from schemas.source import Problem, SourceError

from . import output
from .app import app
from .envelope import draw_plan
from .errors import InvalidInput, SafetyRefusal
from .inputs import Inputs, open_inputs
from .plan import Plan, plan_matrix
from .plan_output import duration, plan_csv, plan_summary, plan_tables

MatrixArg = Annotated[Path, typer.Argument(help="Run-matrix YAML file.", show_default=False)]
MatrixRigOption = Annotated[
    str | None,
    typer.Option("--rig", help="Rig name or file; default: the matrix's own rig, else ttp."),
]


class Format(StrEnum):
    table = "table"
    csv = "csv"
    json = "json"


class OrderChoice(StrEnum):
    as_written = "as-written"
    shortest = "shortest"


def _open(matrix: Path, rig: str | None) -> Inputs:
    try:
        return open_inputs(matrix, rig)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None


def _plan(inputs: Inputs, order: str) -> Plan:
    try:
        return plan_matrix(inputs.matrix, inputs.rig, order)
    except CtsCoreError as exc:  # e.g. a rig without a collision envelope
        raise InvalidInput(f"{inputs.rig_path}: {exc}") from None


def refusal_problems(plan: Plan, file: Path) -> list[Problem]:
    """Each refused point as a FILE:LINE:COLUMN problem at the place it was written."""
    problems = [Problem(str(file), 0, 0, problem) for problem in plan.park_problems]
    for p in plan.points:
        if p.ok:
            continue
        m = p.point
        pose = f"x_mm={m.x_mm:g}, y_mm={m.y_mm:g}, alpha_deg={m.alpha_deg:g}"
        problems.append(
            m.origin.problem(f"run {m.run} point {m.index} ({pose}) refused: {p.reason}")
        )
    return problems


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


@app.command()
def validate(matrix: MatrixArg, rig: MatrixRigOption = None) -> None:
    """Check a run matrix: format, ranges, and that the rig can reach every pose."""
    inputs = _open(matrix, rig)
    plan = _plan(inputs, "as-written")
    problems = refusal_problems(plan, matrix)
    if problems:
        raise InvalidInput("\n".join(str(p) for p in problems))
    runs = len(inputs.matrix.runs)
    output.plain(
        f"{matrix}: valid: campaign '{plan.campaign}' on rig '{plan.rig}', "
        f"{_count(runs, 'run')}, {_count(len(plan.points), 'point')}, "
        f"about {duration(plan.total_s)}"
    )


@app.command()
def plan(
    matrix: MatrixArg,
    rig: MatrixRigOption = None,
    fmt: Annotated[Format, typer.Option("--format", help="Output format.")] = Format.table,
    order: Annotated[
        OrderChoice,
        typer.Option(
            "--order",
            help="as-written keeps the approach order; shortest reorders "
            "points within each run to cut move time.",
        ),
    ] = OrderChoice.as_written,
) -> None:
    """Dry run: every point with its mover targets, move time and status. No hardware."""
    inputs = _open(matrix, rig)
    result = _plan(inputs, order.value)
    if fmt is Format.json:
        output.print_json(result.as_json())
    elif fmt is Format.csv:
        output.stdout.file.write(plan_csv(result))
    else:
        output.plain(
            f"Plan of campaign '{result.campaign}' on rig '{result.rig}' ({result.order} order)"
        )
        for table in plan_tables(result):
            output.stdout.print(table)
        for line in plan_summary(result):
            output.plain(line)
    if result.park_problems:
        raise SafetyRefusal(f"{result.park_problems[0]}; nothing was moved")
    if result.refused:
        raise SafetyRefusal(
            f"{result.refused} of {len(result.points)} points refused (see their reasons); "
            "nothing was moved"
        )


@app.command()
def envelope(
    matrix: MatrixArg,
    png: Annotated[Path, typer.Option("--png", help="PNG to write; other thetas get -theta<deg>.")],
    rig: MatrixRigOption = None,
) -> None:
    """Draw the test section, parent, the store at every planned point and the paths."""
    inputs = _open(matrix, rig)
    result = _plan(inputs, "as-written")
    try:
        png.parent.mkdir(parents=True, exist_ok=True)
        written = draw_plan(inputs.rig, result, png)
    except OSError as exc:
        raise InvalidInput(f"cannot write {png}: {exc}") from None
    for path in written:
        output.plain(str(path))
    if not result.safe:
        raise SafetyRefusal(
            f"{result.refused} of {len(result.points)} points refused (marked in red)"
        )


@app.command()
def schema() -> None:
    """Print the run-matrix JSON Schema (for editors with the YAML language server)."""
    output.stdout.file.write(json.dumps(run_matrix_schema(), indent=2) + "\n")

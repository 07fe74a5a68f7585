"""`cts validate`, `cts plan`, `cts envelope` and `cts schema`: run matrices before any hardware."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from campaign import output
from campaign.cli.common import open_matrix
from campaign.cli.options import Format, MatrixArg, MatrixRigOption, OrderChoice, OrderOption
from campaign.errors import InvalidInput, SafetyRefusal


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def validate(matrix: MatrixArg, rig: MatrixRigOption = None) -> None:
    """Check a run matrix: format, ranges, and that the rig can reach every pose."""
    # Not campaign.planning.output: its tables would load rich for one line of text.
    from campaign.planning.plan import plan_or_exit, refusal_problems

    inputs = open_matrix(matrix, rig)
    plan = plan_or_exit(inputs, OrderChoice.as_written.value)
    problems = refusal_problems(plan, matrix)
    if problems:
        raise InvalidInput("\n".join(str(p) for p in problems))
    runs = len(inputs.matrix.runs)
    output.plain(
        f"{matrix}: valid: campaign '{plan.campaign}' on rig '{plan.rig}', "
        f"{_count(runs, 'run')}, {_count(len(plan.points), 'point')}, "
        f"about {output.duration(plan.total_s)}"
    )


def plan(
    matrix: MatrixArg,
    rig: MatrixRigOption = None,
    fmt: Annotated[Format, typer.Option("--format", help="Output format.")] = Format.table,
    order: OrderOption = OrderChoice.as_written,
) -> None:
    """Dry run: every point with its mover targets, move time and status. No hardware."""
    from campaign.planning.output import plan_csv, plan_summary, plan_tables
    from campaign.planning.plan import plan_or_exit

    inputs = open_matrix(matrix, rig)
    result = plan_or_exit(inputs, order.value)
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


def envelope(
    matrix: MatrixArg,
    png: Annotated[Path, typer.Option("--png", help="PNG to write; other thetas get -theta<deg>.")],
    rig: MatrixRigOption = None,
) -> None:
    """Draw the test section, parent, the store at every planned point and the paths."""
    from campaign.planning.envelope import draw_plan  # matplotlib loads here, for this command
    from campaign.planning.plan import plan_or_exit

    inputs = open_matrix(matrix, rig)
    result = plan_or_exit(inputs, OrderChoice.as_written.value)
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


def schema() -> None:
    """Print the run-matrix JSON Schema (for editors with the YAML language server)."""
    from schemas.matrix_schema import run_matrix_schema

    output.stdout.file.write(json.dumps(run_matrix_schema(), indent=2) + "\n")

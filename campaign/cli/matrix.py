"""`cts validate`, `cts plan`, `cts envelope` and `cts schema`: run matrices before any hardware."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from campaign import output
from campaign.cli.common import open_matrix
from campaign.cli.options import (
    APPROACH_DIRECTION,
    ApproachChoice,
    ApproachOption,
    Format,
    JsonOption,
    MatrixArg,
    MatrixRigOption,
    OrderChoice,
    OrderOption,
    ReportFormat,
    ReportFormatOption,
    TableFormatOption,
    chosen_format,
    json_wanted,
)
from campaign.errors import InvalidInput, SafetyRefusal

if TYPE_CHECKING:
    from campaign.planning import Approach, Checked, Plan
    from schemas.trajectory_setup import Trajectory


def _approach(choice: ApproachChoice) -> Approach:
    from campaign.planning import Approach

    return Approach(APPROACH_DIRECTION[choice])


def _safety_exit(plan: Plan) -> None:
    """Exit 3 when the route refuses anything: a point, or a move to park."""
    if plan.park_problems:
        raise SafetyRefusal(f"{plan.park_problems[0]}; nothing was moved")
    if plan.refused:
        raise SafetyRefusal(
            f"{plan.refused} of {len(plan.points)} points refused (see their reasons); "
            "nothing was moved"
        )


def _count(n: int, noun: str) -> str:
    if n == 1:
        return f"{n} {noun}"
    return f"{n} {noun[:-1]}ies" if noun.endswith("y") else f"{n} {noun}s"


def validate(
    matrix: MatrixArg,
    rig: MatrixRigOption = None,
    order: OrderOption = OrderChoice.as_written,
    approach: ApproachOption = ApproachChoice.positive,
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Check a run matrix: format, ranges, and that the rig can reach every pose safely.

    Every independent problem is listed at once. Exit 2 for a matrix that is invalid or
    asks for poses outside the workspace; exit 3 when the only problems are unsafe legs
    of the route (collisions).
    """
    from campaign.planning import check_matrix

    checked = check_matrix(matrix, rig, order.value, _approach(approach))
    if json_wanted(as_json, fmt):
        output.print_json(_validation_json(matrix, checked))
    if checked.problems:
        text = "\n".join(str(p) for p in checked.problems)
        raise InvalidInput(text) if checked.invalid else SafetyRefusal(text)
    plan = checked.plan
    assert plan is not None  # no problem: everything was planned
    if not json_wanted(as_json, fmt):
        estimate = plan.estimate
        flown = _trajectories(plan)
        trajectories = (
            f", {_count(len(flown), 'trajectory')} (up to {sum(t.evaluations for t in flown)} "
            "rig poses)"
            if flown
            else ""
        )
        output.plain(
            f"{matrix}: valid: campaign '{plan.campaign}' on rig '{plan.rig}', "
            f"{_count(_runs(plan), 'run')}, {_count(len(plan.points), 'point')}{trajectories}, "
            f"about {output.duration(estimate.total_s)} ({estimate.parts()})"
        )


def _runs(plan: Plan) -> int:
    return len({p.point.run for p in plan.points})


def _trajectories(plan: Plan) -> list[Trajectory]:
    """The plan's captive trajectories (docs/trajectory.md)."""
    return [p.point.trajectory for p in plan.trajectories if p.point.trajectory is not None]


def _validation_json(matrix: Path, checked: Checked) -> dict[str, object]:
    """`cts validate --json`: the verdict, every problem, and the entry's size and time."""
    plan = checked.plan
    verdict = "valid" if not checked.problems else "invalid" if checked.invalid else "unsafe"
    return {
        "matrix": str(matrix),
        "verdict": verdict,
        "problems": [
            {"file": p.file, "line": p.line, "column": p.column, "message": p.message}
            for p in checked.problems
        ],
        "campaign": None if plan is None else plan.campaign,
        "rig": None if plan is None else plan.rig,
        "runs": None if plan is None or checked.problems else _runs(plan),
        "points": None if plan is None or checked.problems else len(plan.points),
        "estimate": None if plan is None or checked.problems else plan.estimate.as_json(),
        # The captive trajectories and the rig poses they may take at most (their time limit).
        "trajectories": None if plan is None or checked.problems else len(_trajectories(plan)),
        "trajectory_rig_poses": None
        if plan is None or checked.problems
        else sum(t.evaluations for t in _trajectories(plan)),
    }


def plan(
    matrix: MatrixArg,
    rig: MatrixRigOption = None,
    fmt: TableFormatOption = Format.table,
    order: OrderOption = OrderChoice.as_written,
    approach: ApproachOption = ApproachChoice.positive,
    as_json: JsonOption = False,
) -> None:
    """Dry run: every point with its legs, mover targets, move time and status. No hardware."""
    fmt = chosen_format(as_json, fmt)
    from campaign.planning import plan_csv, plan_or_exit, plan_summary, plan_tables

    inputs = open_matrix(matrix, rig)
    result = plan_or_exit(inputs, order.value, _approach(approach))
    if fmt is Format.json:
        output.print_json(result.as_json())
    elif fmt is Format.csv:
        output.stdout.file.write(plan_csv(result))
    else:
        output.plain(
            f"Plan of campaign '{result.campaign}' on rig '{result.rig}' ({result.order} order)"
        )
        for run in plan_tables(result):
            output.print_table(run.table, run.notes)
        for line in plan_summary(result):
            output.plain(line)
    _safety_exit(result)


def envelope(
    matrix: MatrixArg,
    png: Annotated[Path, typer.Option("--png", help="PNG to write; other thetas get -theta<deg>.")],
    rig: MatrixRigOption = None,
    order: OrderOption = OrderChoice.as_written,
    approach: ApproachOption = ApproachChoice.positive,
    force: Annotated[bool, typer.Option("--force", help="Replace existing PNGs.")] = False,
) -> None:
    """Draw the test section, parent, the store at every planned point and the paths."""
    from campaign.files import check_outputs
    from campaign.planning import (
        draw_plan,  # matplotlib loads here, for this command
        envelope_paths,
        plan_or_exit,
    )

    inputs = open_matrix(matrix, rig)
    result = plan_or_exit(inputs, order.value, _approach(approach))
    if png.parent.is_dir():  # a folder still to make holds nothing to replace
        check_outputs([("picture", p) for p in envelope_paths(result, png)], force)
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

"""Every independent problem of a run matrix at once (`cts validate`): its format, then in
what is left of it the rig's ranges, then the poses and the legs the rig cannot make.

A problem of one kind never hides one of another: a wrong grid step is reported with
the theta out of range of another run and the unreachable point of a third
(schemas.salvage keeps what is valid). A run outside the rig's ranges is not planned
(each of its points would only repeat that); refusals are grouped per point
(campaign.planning.plan.refusal_problems).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from campaign.planning.approach import Approach
from campaign.planning.inputs import open_rig_file
from campaign.planning.plan import Order, Plan, plan_matrix, refusal_problems
from cts_core.errors import CtsCoreError
from schemas.expand import check_conditions, run_in_range
from schemas.salvage import load_matrix_salvaged
from schemas.source import Problem, SourceError
from schemas.steps import STEP_SCHEMAS, StepSchema


@dataclass(frozen=True)
class Checked:
    """What checking a matrix found: every problem, and whether any is more than a
    safety refusal (a collision): then the matrix is invalid (exit 2), else unsafe (3)."""

    problems: list[Problem]
    invalid: bool
    plan: Plan | None  # of what could be planned; None when nothing could


def check_matrix(
    matrix_path: Path,
    rig_option: str | None,
    order: Order = "as-written",
    approach: Approach | None = None,
    steps: tuple[StepSchema, ...] = STEP_SCHEMAS,
) -> Checked:
    """Every problem of the matrix (its points may hold these kinds of step) and its rig,
    of every kind, in one list."""
    salvaged = load_matrix_salvaged(matrix_path, steps)
    problems = list(salvaged.problems)
    matrix = salvaged.matrix
    if matrix is None:
        return Checked(problems, True, None)
    try:
        spec, rig_path, _ = open_rig_file(matrix, rig_option)
    except SourceError as exc:
        return Checked(problems + exc.problems, True, None)
    rig = spec.to_rig()
    ranges = check_conditions(matrix, rig)
    runs = tuple(run for run in matrix.runs if run_in_range(run, rig))
    invalid = bool(problems or ranges)
    problems += ranges
    if not runs:
        return Checked(problems, invalid, None)
    try:
        plan = plan_matrix(replace(matrix, runs=runs), rig, order, approach)
    except CtsCoreError as exc:  # a rig without a collision envelope: nothing can be checked
        return Checked([*problems, Problem(str(rig_path), 0, 0, str(exc))], True, None)
    limits = any(not p.ok and p.refusal is None for p in plan.points)
    problems += refusal_problems(plan, matrix_path, numbered=not salvaged.cut)
    return Checked(problems, invalid or limits, plan)

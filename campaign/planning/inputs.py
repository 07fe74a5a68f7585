"""Opening a run matrix and its rig the same way for every command."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from campaign.errors import InvalidInput
from cts_core.rig import Rig
from schemas.expand import ExpandedMatrix, check_conditions, load_matrix
from schemas.rig import RigFile, load_rig_file
from schemas.source import Problem, SourceError
from schemas.steps import STEP_SCHEMAS, StepSchema

DEFAULT_RIG = "ttp"


@dataclass(frozen=True)
class Inputs:
    """A matrix with the rig it runs on, both exactly as read from disk."""

    matrix: ExpandedMatrix
    rig: Rig
    rig_path: Path
    rig_text: str


def open_inputs(
    matrix_path: Path, rig_option: str | None, steps: tuple[StepSchema, ...] = STEP_SCHEMAS
) -> Inputs:
    """The matrix, expanded (its points may hold these kinds of step), and its rig: `--rig`
    if given, else the matrix's own, else ttp.

    Raises SourceError listing every problem, including Mach, pressure or theta
    outside the rig's ranges.
    """
    matrix = load_matrix(matrix_path, steps)
    spec, path, text = open_rig_file(matrix, rig_option)
    rig = spec.to_rig()
    problems = check_conditions(matrix, rig)
    if problems:
        raise SourceError(problems)
    return Inputs(matrix=matrix, rig=rig, rig_path=path, rig_text=text)


def open_rig_file(matrix: ExpandedMatrix, rig_option: str | None) -> tuple[RigFile, Path, str]:
    """The rig a matrix runs on: `--rig` if given, else the matrix's own, else ttp."""
    if rig_option is not None:
        return load_rig_file(rig_option)
    if matrix.rig is not None:
        return _rig_from_matrix(matrix, matrix.rig)
    return load_rig_file(DEFAULT_RIG)


def _rig_from_matrix(matrix: ExpandedMatrix, rig_name: str) -> tuple[RigFile, Path, str]:
    """The rig file the matrix names; rig_name is matrix.rig, known here not to be None."""
    try:
        return load_rig_file(rig_name, base_dir=matrix.file.parent)
    except SourceError as exc:
        # Point at the matrix's `rig:` line too, so the user knows who asked for it.
        where = Problem(str(matrix.file), 0, 0, f"rig '{matrix.rig}' named by this matrix")
        raise SourceError([where, *exc.problems]) from None


def open_inputs_or_exit(
    matrix_path: Path, rig_option: str | None, steps: tuple[StepSchema, ...] = STEP_SCHEMAS
) -> Inputs:
    """`open_inputs` for a command: every problem as FILE:LINE:COLUMN, exit 2; not only
    the first kind found, but every independent one (campaign.planning.check)."""
    try:
        return open_inputs(matrix_path, rig_option, steps)
    except SourceError:
        from campaign.planning.check import check_matrix  # it plans: only when needed

        problems = check_matrix(matrix_path, rig_option, steps=steps).problems
        raise InvalidInput(str(SourceError(problems))) from None

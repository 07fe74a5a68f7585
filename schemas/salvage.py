"""The rest of a run matrix that has problems, so that every independent problem is found
at once (`cts validate`): the file's format problems, and then, in what is left, the
rig's ranges and the poses the rig cannot reach.

A matrix with problems is validated once (pydantic reports every problem of that pass);
then the smallest parts that hold a problem are cut away: a point item, else its run, a
key of `defaults`, an unknown top-level key. What is left is validated again (cutting
silently what the cuts themselves make invalid: a run left with no points) and
expanded, every value keeping the line it was written on.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

from pydantic import ValidationError

from .expand import ExpandedMatrix, expand, read_matrix_doc
from .matrix import RunMatrix, matrix_model
from .source import Mark, Path, Problem, SourceDoc, SourceError
from .steps import STEP_SCHEMAS, StepSchema
from .validation import error_paths, problems_of

MAX_ROUNDS = 4  # a cut can leave a run with no points, then a matrix with no runs


@dataclass(frozen=True)
class Salvaged:
    """The matrix as far as it could be read, and every problem met reading it."""

    matrix: ExpandedMatrix | None  # None: nothing could be kept
    problems: list[Problem]
    cut: bool  # parts were cut away: the points' indices are not the file's


def load_matrix_salvaged(path: FilePath, steps: tuple[StepSchema, ...] = STEP_SCHEMAS) -> Salvaged:
    """`schemas.expand.load_matrix`, but keeping what is valid instead of stopping."""
    try:
        text, doc = read_matrix_doc(path)
    except SourceError as exc:
        return Salvaged(None, exc.problems, False)
    matrix, kept, problems = _validate(doc, matrix_model(steps))
    if matrix is None:
        return Salvaged(None, problems, bool(problems))
    try:
        expanded = expand(matrix, kept, path, text, steps)
    except SourceError as exc:  # CSV files, duplicate ids, programs, the size: stop here
        return Salvaged(None, problems + exc.problems, bool(problems))
    return Salvaged(expanded, problems, bool(problems))


def _validate(
    doc: SourceDoc, model: type[RunMatrix]
) -> tuple[RunMatrix | None, SourceDoc, list[Problem]]:
    problems: list[Problem] = []
    current = doc
    for round_ in range(MAX_ROUNDS):
        try:
            return model.model_validate(current.data), current, problems
        except ValidationError as exc:
            if round_ == 0:  # later rounds only meet what the cuts made
                problems = problems_of(model, current, exc)
            cuts = {_part(path) for path in error_paths(exc)}
            if None in cuts or not isinstance(current.data, dict):
                return None, current, problems
            current = _without(current, {c for c in cuts if c is not None})
    return None, current, problems


def _part(path: Path) -> Path | None:
    """The smallest part of the matrix that holds a problem at `path`; None: nothing can
    be cut (the runs list itself, the rig, the file's top level)."""
    if len(path) >= 4 and path[0] == "runs" and path[2] == "points":
        return path[:4]
    if len(path) >= 2 and path[0] == "runs":
        return path[:2]
    if len(path) >= 2 and path[0] == "defaults":
        return path[:2]
    if len(path) >= 1 and path[0] not in ("runs", "rig", "campaign", "defaults"):
        return path[:1]  # an unknown key, or tunnel_times: the estimate alone needs it
    return None


def _without(doc: SourceDoc, cuts: set[Path]) -> SourceDoc:
    """The document without the parts `cuts` names, every kept value at its own line."""
    data = copy.deepcopy(doc.data)
    for part in cuts:
        if part[0] != "runs":
            parent = data if len(part) == 1 else data.get(part[0])
            if isinstance(parent, dict):
                parent.pop(part[-1], None)
    runs = data.get("runs")
    renumber: dict[Path, Path] = {}
    if isinstance(runs, list):
        kept_runs: list[Any] = []
        for i, run in enumerate(runs):
            if ("runs", i) in cuts:
                continue
            new_i = len(kept_runs)
            renumber[("runs", i)] = ("runs", new_i)
            points = run.get("points") if isinstance(run, dict) else None
            if isinstance(points, list):
                kept = [j for j in range(len(points)) if ("runs", i, "points", j) not in cuts]
                for new_j, j in enumerate(kept):
                    renumber[("runs", i, "points", j)] = ("runs", new_i, "points", new_j)
                run["points"] = [points[j] for j in kept]
            kept_runs.append(run)
        data["runs"] = kept_runs
    return SourceDoc(
        file=doc.file,
        data=data,
        value_marks=_moved(doc.value_marks, cuts, renumber),
        key_marks=_moved(doc.key_marks, cuts, renumber),
    )


def _moved(
    marks: dict[Path, Mark], cuts: set[Path], renumber: dict[Path, Path]
) -> dict[Path, Mark]:
    result: dict[Path, Mark] = {}
    for path, mark in marks.items():
        new = _renumbered(path, cuts, renumber)
        if new is not None:
            result[new] = mark
    return result


def _renumbered(path: Path, cuts: set[Path], renumber: dict[Path, Path]) -> Path | None:
    if any(path[: len(c)] == c for c in cuts):
        return None
    for depth in (4, 2):  # a point inside a run first, then the run
        head = path[:depth]
        if len(head) == depth and head in renumber:
            return renumber[head] + path[depth:]
    if path[:1] == ("runs",) and len(path) >= 2:
        return None  # inside a run that is gone
    return path

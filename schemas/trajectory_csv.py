"""CSV files referenced from a run matrix: trajectories of poses (columns x_mm, y_mm,
alpha_deg), and the tables of numbers other formats read the same way."""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path

from .files import MAX_CSV_BYTES, FileRefused, read_bounded_text
from .source import Problem

COLUMNS = ("x_mm", "y_mm", "alpha_deg")


@dataclass(frozen=True)
class CsvPose:
    x_mm: float
    y_mm: float
    alpha_deg: float
    line: int


def _fields(line: str) -> list[tuple[str, int]]:
    """Fields of a comma-separated line with their 1-based columns (no quoting in this format)."""
    fields, column = [], 1
    for raw in line.split(","):
        fields.append((raw.strip(), column + len(raw) - len(raw.lstrip())))
        column += len(raw) + 1
    return fields


# Problems listed per file: a person fixes the first ones and runs again.
MAX_PROBLEMS = 50


def read_trajectory(path: Path, shown: str, max_rows: int) -> tuple[list[CsvPose], list[Problem]]:
    """Poses of a trajectory file and every problem in it (`read_table`)."""
    rows, problems = read_table(path, shown, COLUMNS, max_rows, "poses")
    return [CsvPose(line=line, **values) for line, values in rows], problems


def read_table(
    path: Path, shown: str, columns: tuple[str, ...], max_rows: int, rows_are: str
) -> tuple[list[tuple[int, dict[str, float]]], list[Problem]]:
    """The rows of a CSV file of numbers with exactly these columns (any order), each with
    its line, and every problem in it.

    Blank lines and lines starting with '#' are skipped. Reading stops after
    `max_rows` + 1 rows, so a huge file cannot fill memory.
    """
    problems: list[Problem] = []
    need = ",".join(columns)
    try:
        text = read_bounded_text(path, MAX_CSV_BYTES)
    except FileNotFoundError:
        return [], [Problem(shown, 0, 0, "CSV file not found")]
    except FileRefused as exc:
        return [], [Problem(shown, 0, 0, f"CSV file {exc}")]
    except (OSError, UnicodeDecodeError) as exc:
        return [], [Problem(shown, 0, 0, f"cannot read CSV file: {exc}")]

    header: list[tuple[str, int]] | None = None
    index: dict[str, int] = {}
    found: list[tuple[int, dict[str, float]]] = []
    rows = 0
    for number, line in enumerate(text.splitlines(), start=1):
        if len(problems) >= MAX_PROBLEMS:
            problems.append(
                Problem(
                    shown,
                    number,
                    1,
                    f"more than {MAX_PROBLEMS} problems: the rest of the file is not read",
                )
            )
            break
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = _fields(line)
        if header is None:
            header = fields
            names = [name for name, _ in fields]
            for name, column in fields:
                if name not in columns:
                    hint = difflib.get_close_matches(name, columns, n=1)
                    extra = f"; did you mean '{hint[0]}'?" if hint else ""
                    problems.append(
                        Problem(shown, number, column, f"unknown column '{name}'{extra}")
                    )
            for name in columns:
                if names.count(name) > 1:
                    problems.append(Problem(shown, number, 1, f"column '{name}' appears twice"))
                elif name not in names:
                    problems.append(
                        Problem(shown, number, 1, f"missing column '{name}' (need {need})")
                    )
            if problems:
                return [], problems
            index = {name: names.index(name) for name in columns}
            continue
        rows += 1
        if rows > max_rows:  # valid or not: a huge file is refused from its size alone
            problems.append(Problem(shown, number, 1, f"more than {max_rows:,} rows: refused"))
            break
        if len(fields) != len(header):
            problems.append(
                Problem(shown, number, 1, f"expected {len(header)} fields, found {len(fields)}")
            )
            continue
        values: dict[str, float] = {}
        for name in columns:
            raw, column = fields[index[name]]
            try:
                value = float(raw)
            except ValueError:
                problems.append(
                    Problem(shown, number, column, f"{name}: expected a number, got {raw!r}")
                )
                continue
            if not math.isfinite(value):
                problems.append(
                    Problem(shown, number, column, f"{name}: must be a finite number, got {raw}")
                )
                continue
            values[name] = value
        if len(values) == len(columns):
            found.append((number, values))
        if len(found) > max_rows:
            break
    if header is None:
        problems.append(Problem(shown, 0, 0, f"CSV file is empty (need a header {need})"))
    elif not found and not problems:
        problems.append(Problem(shown, 0, 0, f"CSV file has a header but no {rows_are}"))
    return found, problems

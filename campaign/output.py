"""Writing to the terminal: data on stdout, messages on stderr."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from rich.console import Console
from rich.table import Table

stdout = Console(highlight=False)
stderr = Console(stderr=True, highlight=False, soft_wrap=True)


def message(text: str) -> None:
    """One line for the operator on stderr (never markup-interpreted)."""
    stderr.print(text, markup=False)


def plain(text: str) -> None:
    """One line on stdout exactly as given: no wrapping, no markup (paths, summaries)."""
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def print_json(obj: Any) -> None:
    """One JSON document on stdout; NaN would not be valid JSON, so it is refused here."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")
    sys.stdout.flush()


def fmt(value: float, digits: int = 4) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return f"{value:.{digits}f}"


def key_value_table(title: str, rows: list[tuple[str, str, str]]) -> Table:
    """A three-column table: quantity, value, unit."""
    table = Table(title=title, title_justify="left", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for name, value, unit in rows:
        table.add_row(name, value, unit)
    return table

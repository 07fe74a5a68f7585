"""Writing to the terminal: data on stdout, messages on stderr.

`stdout` and `stderr` are rich Consoles, made on first use (module `__getattr__`):
rich costs tens of milliseconds to import, and `cts ik --json`, `cts validate` or a
one-line error never need it.

Nothing printed is ever cut: on a pipe or a file (`cts plan m.yaml | tee plan.txt`)
stdout has no width to fit, so every table keeps its full width; on a narrow terminal
`print_table` wraps the headers and the text first and folds a value onto the next
line only where nothing else fits.
"""

from __future__ import annotations

import errno
import json
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table

    from drivers.status import TimeBase

    stdout: Console
    stderr: Console

# The width of stdout when it is not a terminal: wider than any table cts prints, so that
# none is ever fitted (cut) to the 80 columns rich assumes for a pipe.
UNCUT_WIDTH = 100_000


def __getattr__(name: str) -> Any:
    """`stdout` and `stderr`, made once on first use; the same objects ever after."""
    if name not in ("stdout", "stderr"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:
            # rich would exit the process (SystemExit) wherever it is: a campaign must
            # instead stop the movers and log why, so the caller gets an OSError.
            self.quiet = True
            raise BrokenPipeError(errno.EPIPE, "stdout was closed")

    consoles = globals()
    if "stdout" not in consoles:
        console = _Console(highlight=False)
        if not console.is_terminal:
            console.width = UNCUT_WIDTH
        consoles["stdout"] = console
    consoles.setdefault("stderr", _Console(stderr=True, highlight=False, soft_wrap=True))
    return consoles[name]


def message(text: str) -> None:
    """One line for the operator on stderr (never markup-interpreted)."""
    __getattr__("stderr").print(text, markup=False)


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


def duration(seconds: float) -> str:
    """1 h 02 min 05 s, for estimates a person plans a shift with."""
    if seconds < 0:
        return f"-{duration(-seconds)}"
    total = round(seconds)
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours} h {minutes:02d} min {secs:02d} s"
    if minutes:
        return f"{minutes} min {secs:02d} s"
    return f"{seconds:.1f} s"


def print_table(table: Table, notes: Sequence[str] = ()) -> None:
    """A table on stdout that is never cut, its title before it and `notes` after it as
    plain lines (a terminal wraps those itself; a file keeps them whole)."""
    console = __getattr__("stdout")
    if table.title:
        plain(str(table.title))
        table.title = None
    _fit(table, console)
    console.print(table)
    for note in notes:
        plain(note)


def _fit(table: Table, console: Console) -> None:
    """Column widths for the console: where the table is too wide, the widest columns
    give way first, down to their longest word (a header wraps, a sentence wraps), and
    only then does rich fold a value; no cell is ever cut short with an ellipsis."""
    from rich.measure import Measurement

    for column in table.columns:
        column.overflow, column.no_wrap = "fold", False
    options = console.options.update_width(UNCUT_WIDTH)  # measured unfitted
    whole = Measurement.get(console, options, table).maximum
    if whole <= console.width:
        return
    # One space between columns instead of two (rich's collapse_padding would do it, but
    # it measures a column one space narrower than it draws it).
    table.padding = (0, 1, 0, 0)
    spans = [
        [Measurement.get(console, options, cell) for cell in (column.header, *column.cells)]
        for column in table.columns
    ]
    low = [max(m.minimum for m in cells) for cells in spans]
    width = [max(m.maximum for m in cells) for cells in spans]
    room = console.width - (Measurement.get(console, options, table).maximum - sum(width))
    while sum(width) > room:
        slack = [w - m for w, m in zip(width, low, strict=True)]
        if max(slack) <= 0:
            break  # every column at its longest word: rich folds what is left
        widest = max((w, i) for i, w in enumerate(width) if slack[i] > 0)[1]
        width[widest] -= 1
    for column, w in zip(table.columns, width, strict=True):
        column.width = w


def key_value_table(title: str, rows: list[tuple[str, str, str]]) -> Table:
    """A three-column table: quantity, value, unit."""
    from rich.table import Table

    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for name, value, unit in rows:
        table.add_row(name, value, unit)
    return table


def wall_time_s(rig_s: float, time_base: TimeBase) -> float:
    """Rig seconds as the wall seconds they take (a scaled simulator runs faster)."""
    scale = time_base.rig_per_wall
    return 0.0 if math.isinf(scale) else rig_s / scale


def estimate(
    rig_s: float, time_base: TimeBase | None, tunnel_s: float = 0.0, then: str = ""
) -> str:
    """A time to go for the operator, on one clock: the wall clock, named when the rig's
    clock is scaled (a simulator at 10x), and the rig's own when it is not waited for at
    all (sim:inf). `tunnel_s` runs on the wall clock whatever the rig's (the tunnel's
    changes, the acquisitions); `then` follows the time, before the clock's name
    (`5.5 s left (wall clock; rig at 10x)`). Every time the runner shows goes
    through here."""
    scale = 1.0 if time_base is None else time_base.rig_per_wall
    if scale == 1.0:
        return f"{duration(rig_s + tunnel_s)}{then}"
    if math.isinf(scale):
        what = "rig and tunnel time" if tunnel_s else "rig time"
        return f"{duration(rig_s + tunnel_s)} of {what}{then} (not waited for)"
    return f"{duration(rig_s / scale + tunnel_s)}{then} (wall clock; rig at {scale:g}x)"

"""Writing to the terminal: data on stdout, messages on stderr.

`stdout` and `stderr` are rich Consoles, made on first use (module `__getattr__`):
rich costs tens of milliseconds to import, and `cts ik --json`, `cts validate` or a
one-line error never need it.
"""

from __future__ import annotations

import errno
import json
import math
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table

    from drivers.status import TimeBase

    stdout: Console
    stderr: Console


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
    consoles.setdefault("stdout", _Console(highlight=False))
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


def key_value_table(title: str, rows: list[tuple[str, str, str]]) -> Table:
    """A three-column table: quantity, value, unit."""
    from rich.table import Table

    table = Table(title=title, title_justify="left", show_header=True, header_style="bold")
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


def estimate(rig_s: float, time_base: TimeBase | None) -> str:
    """A time to go for the operator, on one clock: the wall clock, named when the rig's
    clock is scaled (a simulator at 10x); the rig's own when it is not waited for at all
    (sim:inf). Every time the runner shows goes through here, so two never disagree."""
    scale = 1.0 if time_base is None else time_base.rig_per_wall
    if scale == 1.0:
        return duration(rig_s)
    if math.isinf(scale):
        return f"{duration(rig_s)} of rig time (not waited for)"
    return f"{duration(rig_s / scale)} (wall clock; the rig's runs {scale:g}x)"

"""What the operator sees: progress, the estimated time left, live potentiometers, results."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import TYPE_CHECKING, Concatenate, ParamSpec, Protocol

from rich.console import Console
from rich.live import Live
from rich.table import Table
from rich.text import Text

from campaign.output import estimate
from campaign.planning import Estimate, PlannedPoint
from campaign.runner.measurement import PointResult
from campaign.runner.progress import Motion, progress_line, time_left
from cts_core.kinematics import Movers3
from cts_core.rig import Rig
from cts_core.uncertainty import COVERAGE_K, Verdict

if TYPE_CHECKING:
    from drivers.status import TimeBase


class Display(Protocol):
    def message(self, text: str) -> None: ...

    def point_started(
        self, planned: PlannedPoint, attempt: int, done: int, total: int, left: Estimate
    ) -> None:
        """A point's attempt begins; `left`: everything still to come (moves, settles, the
        tunnel's changes and acquisitions: campaign.planning.estimate_time)."""
        ...

    def running(self, what: str, timeout_s: float) -> AbstractContextManager[None]:
        """A step of the tunnel's side runs in the block: a live line with its time."""
        ...

    def sample(self, motion: Motion, pot_mm: Movers3, elapsed_s: float) -> None:
        """Every potentiometer sample of a motion (a leg, a settle): the live line."""
        ...

    def point_measured(self, result: PointResult) -> None: ...

    def close(self) -> None: ...


VERDICT_TEXT = {Verdict.IN: "in tolerance", Verdict.OUT: "OUT OF TOLERANCE"}


def verdict_text(result: PointResult) -> str:
    """The verdict in words; undecided with the expanded uncertainty it could not see past."""
    if result.verdict is not Verdict.UNDECIDED:
        return VERDICT_TEXT[result.verdict]
    u = result.uncertainty
    k = COVERAGE_K
    around = "" if u is None else f" (±{k * u.position_mm:.4f} mm, ±{k * u.alpha_deg:.5f} deg)"
    return f"UNDECIDED: the uncertainty{around} cannot tell in from out"


def result_line(result: PointResult, time_base: TimeBase | None = None) -> str:
    """The verdict of one attempt, as one line above its table."""
    p = result.planned.point
    colour = {Verdict.IN: "green", Verdict.OUT: "red"}.get(result.verdict, "yellow")
    verdict = f"[{colour}]{verdict_text(result)}[/{colour}]"
    return (
        f"{p.run} point {p.index}, attempt {result.attempt}: {verdict} "
        f"(tolerance {p.tolerance_position_mm:g} mm, {p.tolerance_alpha_deg:g} deg; "
        f"moved in {estimate(result.move_s, time_base)})"
    )


def result_table(result: PointResult) -> Table:
    """Commanded versus measured movers and pose, with the errors."""
    table = Table(header_style="bold")
    for name in ("", "commanded", "measured", "error"):
        table.add_column(name, justify="right" if name else "left", no_wrap=True)
    c, m, e = result.commanded, result.measured, result.error
    for key, unit, digits in (
        ("x_mm", "x mm", 4),
        ("y_mm", "y mm", 4),
        ("alpha_deg", "alpha deg", 5),
        ("dx_mm", "dx mm", 4),
        ("dyf_mm", "dyf mm", 4),
        ("dym_mm", "dym mm", 4),
    ):
        measured = "-" if m is None else f"{getattr(m, key):.{digits}f}"
        error = "-" if e is None else f"{getattr(e, key):+.{digits}f}"
        table.add_row(unit, f"{getattr(c, key):.{digits}f}", measured, error)
    return table


def compact_line(
    result: PointResult, done: int, total: int, time_base: TimeBase | None = None
) -> str:
    """One attempt in one line, for scripted runs and pipes: where, verdict, errors, time."""
    p = result.planned.point
    verdict = verdict_text(result)
    e = result.error
    errors = (
        "no measured pose"
        if e is None
        else f"error {math.hypot(e.x_mm, e.y_mm):.4f} mm, {e.alpha_deg:+.5f} deg"
    )
    return (
        f"[{done}/{total}] {p.run} point {p.index}, attempt {result.attempt}: {verdict}; "
        f"{errors}; moved in {estimate(result.move_s, time_base)}"
    )


class _Running:
    """The live line of a step that runs: its name, its time against its timeout."""

    def __init__(self, what: str, timeout_s: float, start_s: float) -> None:
        self.what, self.timeout_s, self.start_s = what, timeout_s, start_s

    def __rich__(self) -> Text:
        elapsed = time.monotonic() - self.start_s
        return Text(f"  {self.what}: running, {elapsed:.1f} s of its {self.timeout_s:g} s timeout")


_P = ParamSpec("_P")


def _unless_lost(
    method: Callable[Concatenate[ConsoleDisplay, _P], None],
) -> Callable[Concatenate[ConsoleDisplay, _P], None]:
    """A write of the display; once one failed (stdout closed: EPIPE, the terminal gone:
    EIO), every later one is dropped: the first failure stops the session, and what it
    says next goes to stderr, not to a pipe that is gone (docs/runner.md, "Signals")."""

    def guarded(self: ConsoleDisplay, /, *args: _P.args, **kwargs: _P.kwargs) -> None:
        if self.lost:
            return
        try:
            method(self, *args, **kwargs)
        except OSError:
            self.lost = True
            raise

    functools.update_wrapper(guarded, method)
    return guarded


class ConsoleDisplay:
    """Live progress on a terminal; plain lines otherwise (logs, CI, pipes).

    `compact` (under `--yes`, or when stdout is not a terminal) gives one line per
    attempt instead of the header and the table: a scripted run's output stays
    readable in a log file, and rendering a table per point would cost more than
    the point itself on a fast rig.
    """

    def __init__(
        self,
        console: Console,
        rig: Rig,
        live: bool | None = None,
        compact: bool | None = None,
        time_base: TimeBase | None = None,
    ) -> None:
        self.console = console
        self.rig = rig
        self.time_base = time_base  # the driver's clock: every time shown is on it (estimate)
        self.live_enabled = console.is_terminal if live is None else live
        self.compact = not console.is_terminal if compact is None else compact
        self._live: Live | None = None
        self._header = ""
        self._count = (0, 0)
        self._shown_motion: Motion | None = None
        self.lost = False  # a write failed: stdout or the terminal is gone

    @_unless_lost
    def message(self, text: str) -> None:
        self._stop_live()
        if self.compact:  # plain text, as for a point's line: rich's rendering costs more
            self.console.file.write(text + "\n")
            self.console.file.flush()
            return
        self.console.print(text, markup=False, highlight=False, soft_wrap=True)

    @_unless_lost
    def point_started(
        self, planned: PlannedPoint, attempt: int, done: int, total: int, left: Estimate
    ) -> None:
        self._count = (done, total)
        if self.compact:
            return
        p = planned.point
        again = f" (attempt {attempt})" if attempt > 1 else ""
        self._header = (
            f"[{done}/{total}] {p.run} point {p.index}{again}: x {p.x_mm:g} mm, y {p.y_mm:g} mm, "
            f"alpha {p.alpha_deg:g} deg; about {self.time_text(left, ' left')}"
        )
        self.console.print(self._header, markup=False, highlight=False, soft_wrap=True)

    def time_text(self, left: Estimate, then: str = "") -> str:
        """A time still to come, on the one clock every time on the screen is on."""
        return time_left(left, self.time_base, then)

    @_unless_lost
    def sample(self, motion: Motion, pot_mm: Movers3, elapsed_s: float) -> None:
        if not self.live_enabled:
            return
        if self._live is None:  # every motion gets the line, park legs too; gone after
            self._live = Live(Text(""), console=self.console, refresh_per_second=10, transient=True)
            self._live.start()
        # Drawn at once when a motion begins: a short leg (a point leg under a fast
        # simulator) may end before the 10 Hz refresh comes round.
        first = motion is not self._shown_motion
        self._shown_motion = motion
        line = progress_line(self.rig, motion, pot_mm, elapsed_s, self.time_base)
        self._live.update(Text(line), refresh=first)

    @contextmanager
    def running(self, what: str, timeout_s: float) -> Iterator[None]:
        """On a terminal, a live line while the step runs (rich redraws it four times a
        second from its own thread: the step's wait is not ours to interrupt)."""
        if not self.live_enabled or self.lost:
            yield
            return
        self._stop_live()
        live = Live(
            _Running(what, timeout_s, time.monotonic()),
            console=self.console,
            refresh_per_second=4,
            transient=True,
        )
        live.start()
        try:
            yield
        finally:
            try:
                live.stop()
            except OSError:  # the terminal is gone: the session stops on it, as on any write
                self.lost = True
                raise

    @_unless_lost
    def point_measured(self, result: PointResult) -> None:
        self._stop_live()
        if self.compact:  # plain text: rich's rendering would cost more than the point
            self.console.file.write(compact_line(result, *self._count, self.time_base) + "\n")
            self.console.file.flush()
            return
        self.console.print(result_line(result, self.time_base), soft_wrap=True)
        self.console.print(result_table(result))

    def _stop_live(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    @_unless_lost
    def close(self) -> None:
        self._stop_live()

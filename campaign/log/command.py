"""Running a command that writes a log under the Ctrl-C/SIGTERM machine (`campaign.interrupts`).

`cts run` takes signals at its own checkpoints and asks the operator. Every other
command that writes a log (`cts calibrate pots`, and any to come) runs its whole body
under `log_command`: Ctrl-C, SIGTERM and SIGHUP never land inside a log write (each is
`campaign.interrupts.shielded`); anywhere else the first one stops the command at once
(after the write it came in), nobody being there to ask, and every later one is ignored
while the command's `with LogWriter(...)` and `finally` blocks finish the log and stop the
movers. The command then fails with one line (exit 1) naming the log. Without it, a
Ctrl-C tore the record being written and left a `NAME.partial` no reader could read.

The command line checks it: there, a `LogWriter` made outside the machine is a
programming error (`campaign.interrupts.Machine.check_log`), so a new command that writes
a log cannot forget it.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from campaign.errors import RunFailed
from campaign.interrupts import MACHINE, AbortSignal, State


@contextmanager
def log_command(what: str, after: str = "the movers are stopped") -> Iterator[None]:
    """The block (a command's body) under the machine; a signal ends it as RunFailed.

    `what` names the command in the line it fails with (`cts calibrate pots`), `after`
    what its own clean-up has done by then (its `finally` closing the driver stops a move)."""
    opened = len(MACHINE.logs)
    try:
        with MACHINE.installed(State.RUNNING, asks=False), MACHINE.waiting():
            yield
    except (KeyboardInterrupt, AbortSignal) as exc:  # KeyboardInterrupt: raised by code
        reason = exc.reason if isinstance(exc, AbortSignal) else "Ctrl-C: stopped"
        logs = MACHINE.logs[opened:]
        kept = f"; its log {logs[-1]} is finished" if logs else ""
        raise RunFailed(f"{what}: {reason}; {after}{kept}") from None

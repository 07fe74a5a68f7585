"""The `cts` command line. Commands stay thin: they parse, call a room of `campaign`, print.

`app.build_app` registers every command; `main` is the entry point.
"""

from __future__ import annotations

import os
import sys

from campaign import output
from campaign.errors import EXIT_FAILED, CliFailure

_TYPER_INTERRUPTED = 130


def main(argv: list[str] | None = None) -> None:
    """Entry point: every failure a user can cause is one stderr line and an exit code.

    Usage errors (unknown option, bad number) are Typer's own, exit code 2.
    """
    from campaign.interrupts import MACHINE

    MACHINE.logs_need_it = True  # every log a command writes is under the signal machine
    try:
        from campaign.cli.app import build_app  # a Ctrl-C while loading is one line too

        words = sys.argv[1:] if argv is None else argv
        build_app(only=words[0] if words else None)(args=argv, prog_name="cts")
    except CliFailure as exc:
        _quiet_if_closed()
        for line in exc.message.splitlines():
            output.message(f"cts: {line}")
        sys.exit(exc.code)
    except SystemExit as exc:
        if exc.code != _TYPER_INTERRUPTED:
            raise
        # Typer turns a Ctrl-C in a command into a silent exit 130; ours is a line and 1.
        output.message("cts: interrupted")
        sys.exit(EXIT_FAILED)
    except KeyboardInterrupt:
        output.message("cts: interrupted")
        sys.exit(EXIT_FAILED)
    except BrokenPipeError:
        # stdout was closed (piped into `head`): what is left goes nowhere, quietly, and
        # the run (if any) has already stopped the movers and logged why.
        _to_nowhere()
        output.message("cts: stdout was closed (broken pipe)")
        sys.exit(EXIT_FAILED)
    finally:
        MACHINE.logs_need_it = False  # a test's own LogWriter after an in-process main()


def _quiet_if_closed() -> None:
    """stdout closed under the command: what Python still holds for it goes nowhere, so that
    the exit says one line, not an `Exception ignored ... BrokenPipeError`."""
    try:
        sys.stdout.flush()
    except OSError:
        _to_nowhere()


def _to_nowhere() -> None:
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())

"""The `cts` command line. Commands stay thin: they parse, call a module, print.

Each group of commands lives in its own `cli_*` module and registers itself on
`campaign.app.app` when imported here.
"""

from __future__ import annotations

import sys

from . import (  # noqa: F401  (registers commands)
    cli_analyze,
    cli_hardware,
    cli_kinematics,
    cli_matrix,
    cli_run,
    output,
)
from .app import app
from .errors import EXIT_FAILED, CliFailure


def main(argv: list[str] | None = None) -> None:
    """Entry point: every failure a user can cause is one stderr line and an exit code.

    Usage errors (unknown option, bad number) are Typer's own, exit code 2.
    """
    try:
        app(args=argv, prog_name="cts")
    except CliFailure as exc:
        for line in exc.message.splitlines():
            output.message(f"cts: {line}")
        sys.exit(exc.code)
    except KeyboardInterrupt:
        output.message("cts: interrupted")
        sys.exit(EXIT_FAILED)

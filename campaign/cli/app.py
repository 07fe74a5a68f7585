"""The Typer application: every `cts` command registered here, in one place.

The command modules import only Typer and the option types at import time;
each command imports what it needs when it runs, so `cts ik` never loads
pandas, matplotlib or the drivers. Typer turns the signature of every command it
is given into options on each start, so `cts NAME ...` is given only NAME's
(imported by name here): the small commands start fast however many there are.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand

from campaign import __version__
from campaign.errors import StdoutClosed

HELP = "Control and data logging for wind-tunnel Captive Trajectory Systems."

# (command, its module in campaign.cli, its function there), in the order of `cts --help`.
COMMANDS = (
    ("ik", "kinematics", "ik"),
    ("fk", "kinematics", "fk"),
    ("validate", "matrix", "validate"),
    ("plan", "matrix", "plan"),
    ("schema", "matrix", "schema"),
    ("envelope", "matrix", "envelope"),
    ("run", "run", "run"),
    ("demo", "run", "demo"),
    ("status", "hardware", "status"),
    ("home", "hardware", "home"),
    ("jog", "motion", "jog"),
    ("park", "motion", "park"),
    ("firmware-sim", "hardware", "firmware_sim"),
    ("daq-sim", "daq", "daq_sim"),
    ("instrument-sim", "daq", "instrument_sim"),
    ("analyze", "analyze", "analyze"),
)
CALIBRATE = "calibrate"
CALIBRATE_COMMANDS = (
    ("pots", "calibrate", "pots"),
    ("geometry", "calibrate", "geometry"),
    ("plan-geometry", "calibrate", "plan_geometry"),
)


class _Command(TyperCommand):
    """A command whose usage line names its arguments the usual way,
    `cts validate [OPTIONS] MATRIX.yaml` (Typer writes a required one as `{matrix}`)."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:  # a click Context
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                name = param.metavar or (param.name or "").upper()
                name = name if param.required else f"[{name}]"
                pieces.append(name + ("..." if param.nargs != 1 else ""))
            else:
                pieces.extend(param.get_usage_pieces(ctx))
        return pieces


def _print_version(value: bool) -> None:
    """`--version` is eager: it answers before Typer asks for a command."""
    if value:
        print(f"cts {__version__}")
        raise typer.Exit(0)


def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the version and exit.", is_eager=True, callback=_print_version
        ),
    ] = False,
) -> None:
    """Every option of the root is handled by its callback."""


def _command(module: str, function: str) -> Callable[..., None]:
    command: Callable[..., None] = getattr(
        importlib.import_module(f"campaign.cli.{module}"), function
    )
    return _said(command)


def _said(function: Callable[..., None]) -> Callable[..., None]:
    """A command whose stdout closes under it (`cts plan ... | head`) stops with a line on
    stderr: click would swallow the broken pipe and exit 1 without a word."""

    @functools.wraps(function)
    def command(*args: Any, **kwargs: Any) -> None:
        try:
            function(*args, **kwargs)
        except BrokenPipeError:
            raise StdoutClosed() from None

    return command


def build_app(only: str | None = None) -> typer.Typer:
    """The `cts` application: every command, in the order `cts --help` lists them.

    `only`: the first word of the command line; when it names a command, that command
    alone is registered (what runs and what its --help shows are the same).
    """
    names = {name for name, _, _ in COMMANDS} | {CALIBRATE}
    wanted = only if only in names else None
    app = typer.Typer(
        name="cts",
        help=HELP,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
    )
    app.callback()(_root)
    for name, module, function in COMMANDS:
        if wanted in (None, name):
            app.command(name, cls=_Command)(_command(module, function))
    if wanted in (None, CALIBRATE):
        calibration = typer.Typer(
            help="Measure what the rig file only assumes: potentiometers, backlash, geometry.",
            no_args_is_help=True,
            rich_markup_mode=None,
        )
        for name, module, function in CALIBRATE_COMMANDS:
            calibration.command(name, cls=_Command)(_command(module, function))
        app.add_typer(calibration, name=CALIBRATE)
    return app

"""The Typer application: every `cts` command registered here, in one place.

The command modules import only Typer and the option types at import time;
each command imports what it needs when it runs, so `cts ik` never loads
pandas, matplotlib or the drivers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

import typer
from typer.core import TyperArgument, TyperCommand

from campaign import __version__
from campaign.cli import analyze, calibrate, daq, hardware, kinematics, matrix, motion, run

HELP = "Control and data logging for wind-tunnel Captive Trajectory Systems."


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


def build_app() -> typer.Typer:
    """The `cts` application with every command, in the order `cts --help` lists them."""
    app = typer.Typer(
        name="cts",
        help=HELP,
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
    )
    app.callback()(_root)
    commands = (
        ("ik", kinematics.ik),
        ("fk", kinematics.fk),
        ("validate", matrix.validate),
        ("plan", matrix.plan),
        ("schema", matrix.schema),
        ("envelope", matrix.envelope),
        ("run", run.run),
        ("demo", run.demo),
        ("status", hardware.status),
        ("home", hardware.home),
        ("jog", motion.jog),
        ("park", motion.park),
        ("firmware-sim", hardware.firmware_sim),
        ("daq-sim", daq.daq_sim),
        ("analyze", analyze.analyze),
    )
    for name, function in commands:
        app.command(name, cls=_Command)(function)
    calibration = typer.Typer(
        help="Measure what the rig file only assumes: potentiometers, backlash, geometry.",
        no_args_is_help=True,
        rich_markup_mode=None,
    )
    calibrate_commands: tuple[tuple[str, Callable[..., None]], ...] = (
        ("pots", calibrate.pots),
        ("geometry", calibrate.geometry),
        ("plan-geometry", calibrate.plan_geometry),
    )
    for name, function in calibrate_commands:
        calibration.command(name, cls=_Command)(function)
    app.add_typer(calibration, name="calibrate")
    return app

"""The Typer application and the options every command shares."""

from __future__ import annotations

from typing import Annotated

import typer

from cts_core.rig import Rig
from schemas.rig import load_rig
from schemas.source import SourceError

from . import __version__, output
from .errors import InvalidInput

app = typer.Typer(
    name="cts",
    help="Control and data logging for wind-tunnel Captive Trajectory Systems.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

RigOption = Annotated[
    str, typer.Option("--rig", help="Built-in rig name or path to a rig YAML file.")
]
JsonOption = Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")]


def open_rig(name_or_path: str) -> Rig:
    try:
        return load_rig(name_or_path)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", help="Print the version and exit.")] = False,
) -> None:
    if version:
        output.stdout.print(f"cts {__version__}")
        raise typer.Exit(0)

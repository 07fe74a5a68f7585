"""`cts ik` and `cts fk`: one pose or one set of movers against a rig."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Annotated

import typer

from campaign import output
from campaign.cli.common import open_rig
from campaign.cli.options import (
    JsonOption,
    ReportFormat,
    ReportFormatOption,
    RigOption,
    json_wanted,
)
from campaign.errors import InvalidInput

if TYPE_CHECKING:
    from campaign.planning import PoseSolution


def _print_solution(title: str, sol: PoseSolution, as_json: bool) -> None:
    if as_json:
        output.print_json(sol.as_json())
        return
    d = sol.as_json()
    f = output.fmt
    rows = [
        ("x", f(d["x_mm"]), "mm"),
        ("y", f(d["y_mm"]), "mm"),
        ("alpha", f(d["alpha_deg"]), "deg"),
        ("theta (sting tip)", f(d["theta_deg"]), "deg"),
        ("beta (support)", f(d["beta_deg"]), "deg"),
        ("dx  (X mover)", f(d["dx_mm"]), "mm"),
        ("dyf (fixed Y mover)", f(d["dyf_mm"]), "mm"),
        ("dym (mobile Y mover)", f(d["dym_mm"]), "mm"),
        ("dx steps", str(d["dx_steps"]), "steps"),
        ("dyf steps", str(d["dyf_steps"]), "steps"),
        ("dym steps", str(d["dym_steps"]), "steps"),
        ("mobile Y rail position", f(d["mobile_rail_mm"]), "mm"),
    ]
    err, bound = d["rounding_error"], d["rounding_bound"]
    rows += [
        ("step rounding error x", f"{err['x_mm']:+.5f}", f"mm (worst {bound['x_mm']:.5f})"),
        ("step rounding error y", f"{err['y_mm']:+.5f}", f"mm (worst {bound['y_mm']:.5f})"),
        (
            "step rounding error alpha",
            f"{err['alpha_deg']:+.6f}",
            f"deg (worst {bound['alpha_deg']:.6f})",
        ),
    ]
    output.print_table(output.key_value_table(f"{title} on rig '{sol.rig}'", rows))


def _report(title: str, solve: Callable[[], PoseSolution], as_json: bool) -> None:
    """Solve, and print the solution; a pose or movers outside the workspace exit 2."""
    from cts_core.errors import CtsCoreError

    try:
        sol = solve()
    except CtsCoreError as exc:
        raise InvalidInput(f"refused: {exc}") from None
    _print_solution(title, sol, as_json)


def ik(
    x: Annotated[float, typer.Option("--x", help="P_M x in the model frame, mm.")],
    y: Annotated[float, typer.Option("--y", help="P_M y in the model frame, mm.")],
    alpha: Annotated[float, typer.Option("--alpha", help="Angle of attack, deg.")],
    theta: Annotated[float, typer.Option("--theta", help="Sting tip angle, deg.")] = 0.0,
    rig: RigOption = "ttp",
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Inverse kinematics: mover displacements and steps for a model pose."""
    from campaign.planning import solve_ik

    the_rig = open_rig(rig)
    solve = partial(solve_ik, the_rig, x, y, alpha, theta)
    _report("Inverse kinematics", solve, json_wanted(as_json, fmt))


def fk(
    dx: Annotated[float, typer.Option("--dx", help="X mover displacement, mm.")],
    dyf: Annotated[float, typer.Option("--dyf", help="Fixed Y mover displacement, mm.")],
    dym: Annotated[float, typer.Option("--dym", help="Mobile Y mover displacement, mm.")],
    theta: Annotated[float, typer.Option("--theta", help="Sting tip angle, deg.")] = 0.0,
    rig: RigOption = "ttp",
    as_json: JsonOption = False,
    fmt: ReportFormatOption = ReportFormat.table,
) -> None:
    """Forward kinematics: model pose for mover displacements."""
    from campaign.planning import solve_fk

    the_rig = open_rig(rig)
    solve = partial(solve_fk, the_rig, dx, dyf, dym, theta)
    _report("Forward kinematics", solve, json_wanted(as_json, fmt))

"""The run-matrix file: a whole wind-tunnel entry as YAML (docs/run-matrix.md).

These models check the shape of the file. Expanding it into points (grids,
CSV trajectories, Mach/pressure lists, repeats) is `schemas.expand`; checking
the points against a rig is the planner's job.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar, cast

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    ModelWrapValidatorHandler,
    PrivateAttr,
    StrictInt,
    Tag,
    create_model,
    model_validator,
)

from .common import NonNegative, Number, Positive, Strict, TunnelTimesSpec
from .steps import STEP_SCHEMAS, StepSchema
from .trajectory import TrajectorySpec

NAME_PATTERN = r"^[A-Za-z0-9._-]+$"
M = TypeVar("M", bound=BaseModel)


def _number_or_list(value: Any) -> str | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return "<number>"
    if isinstance(value, list):
        return "<list>"
    return None


NumberOrList = Annotated[
    Annotated[Number, Tag("<number>")]
    | Annotated[list[Number], Tag("<list>"), Field(min_length=1)],
    Discriminator(
        _number_or_list,
        custom_error_type="number_or_list",
        custom_error_message="expected a number or a non-empty list of numbers",
    ),
]


class Tolerance(Strict):
    """How far the measured pose may be from the commanded one; unset fields inherit."""

    position_mm: Positive | None = None
    alpha_deg: Positive | None = None


class Overrides(Strict):
    """Settings that the campaign defaults give and any run or point may override. The
    steps of a point (`acquire`, `conditions`, ...) are among them too: `matrix_model` adds
    one field per kind of step in `schemas.steps.STEP_SCHEMAS`."""

    # Built only when used: the models a file is validated with are matrix_model()'s.
    model_config = ConfigDict(**Strict.model_config, defer_build=True)

    settle_s: NonNegative | None = None
    tolerance: Tolerance | None = None


class Defaults(Overrides):
    pass


class AxisRange(Strict):
    """start, start + step, ... up to stop, which is included when it falls on a step."""

    start: Number
    stop: Number
    step: Number

    @model_validator(mode="after")
    def _step_goes_somewhere(self) -> AxisRange:
        if self.step == 0:
            raise ValueError("step must not be zero")
        if (self.stop - self.start) * self.step < 0:
            raise ValueError(
                f"step {self.step:g} has the wrong sign to go from {self.start:g} to {self.stop:g}"
            )
        return self

    def count(self) -> int:
        """How many values, computed without building them (a tiny step must not hang)."""
        span = (self.stop - self.start) / self.step
        return int(span + 1e-9 * max(1.0, span)) + 1

    def values(self) -> list[float]:
        return [float(self.start + k * self.step) for k in range(self.count())]


def _axis_kind(value: Any) -> str | None:
    if isinstance(value, dict):
        return "<range>"
    return _number_or_list(value)


AxisValue = Annotated[
    Annotated[Number, Tag("<number>")]
    | Annotated[list[Number], Tag("<list>"), Field(min_length=1)]
    | Annotated[AxisRange, Tag("<range>")],
    Discriminator(
        _axis_kind,
        custom_error_type="axis_value",
        custom_error_message="expected a number, a non-empty list of numbers, "
        "or {start, stop, step}",
    ),
]

POSE_AXES = ("x_mm", "y_mm", "alpha_deg")


class Grid(Strict):
    """A grid of poses; axes vary like nested loops in the order written, the last fastest."""

    x_mm: AxisValue
    y_mm: AxisValue
    alpha_deg: AxisValue
    _order: tuple[str, ...] = PrivateAttr(default=POSE_AXES)

    @model_validator(mode="wrap")
    @classmethod
    def _remember_order(cls, data: Any, handler: ModelWrapValidatorHandler[Grid]) -> Grid:
        grid = handler(data)
        if isinstance(data, dict):
            # A private attribute, so the frozen model allows it.
            grid._order = tuple(k for k in data if k in POSE_AXES)
        return grid

    @property
    def order(self) -> tuple[str, ...]:
        return self._order


class PosePoint(Overrides):
    x_mm: Number
    y_mm: Number
    alpha_deg: Number


class GridPoints(Overrides):
    grid: Grid


class WaypointPose(Strict):
    x_mm: Number
    y_mm: Number
    alpha_deg: Number


class WaypointItem(Strict):
    """A pose moved through on the way to the point after it (a detour's intermediate
    pose), never measured or decided; it has no settings of its own."""

    waypoint: WaypointPose = Field(
        description="Moved through on the way to the next point of the run; not measured"
    )


class CsvPoints(Overrides):
    csv: str = Field(
        min_length=1, description="Columns x_mm, y_mm, alpha_deg; path relative to the matrix"
    )


def _point_kind(value: Any) -> str | None:
    if not isinstance(value, dict):
        return None
    if "grid" in value:
        return "<grid>"
    if "csv" in value:
        return "<csv>"
    if "waypoint" in value:
        return "<waypoint>"
    return "<pose>"


_POINT_ITEM = Discriminator(
    _point_kind,
    custom_error_type="point_item",
    custom_error_message="expected a point {x_mm, y_mm, alpha_deg}, a {grid: ...}, a {csv: FILE} "
    "or a {waypoint: {x_mm, y_mm, alpha_deg}}",
)
PointItem = Annotated[
    Annotated[PosePoint, Tag("<pose>")]
    | Annotated[GridPoints, Tag("<grid>")]
    | Annotated[CsvPoints, Tag("<csv>")]
    | Annotated[WaypointItem, Tag("<waypoint>")],
    _POINT_ITEM,
]


class Run(Overrides):
    """One tunnel condition (or a list of them) and the poses to visit there, or the
    captive trajectory to fly there."""

    id: str = Field(pattern=NAME_PATTERN, max_length=64)
    mach: NumberOrList
    pressure_bar: NumberOrList
    theta_deg: Number = Field(description="Sting tip angle, set by hand; fixed for the run")
    repeat: StrictInt = Field(default=1, ge=1, le=1000)
    order: Literal["any", "as-written"] = Field(
        default="any",
        description="as-written: `--order shortest` leaves this run in the order written",
    )
    points: Annotated[list[PointItem], Field(min_length=1)] | None = None
    trajectory: TrajectorySpec | None = Field(
        default=None,
        description="A captive trajectory flown from the measured loads (docs/trajectory.md)",
    )

    @model_validator(mode="after")
    def _points_or_trajectory(self) -> Run:
        if (self.points is None) == (self.trajectory is None):
            raise ValueError(
                "give the run's points, or its trajectory (a run flies one or visits the other)"
            )
        return self


# At run time the name `RunMatrix` is `matrix_model()`: this class with the built-in steps.
class RunMatrix(Strict):
    """A run-matrix file as written on disk."""

    model_config = ConfigDict(**Strict.model_config, defer_build=True)

    campaign: str = Field(pattern=NAME_PATTERN, max_length=100)
    rig: str | None = Field(
        default=None, description="Built-in rig name or path relative to this file"
    )
    defaults: Defaults = Field(default_factory=Defaults)
    runs: list[Run] = Field(min_length=1)
    # The tunnel's times for the estimate, over the rig file's `tunnel.times`.
    tunnel_times: TunnelTimesSpec | None = None


def step_fields(steps: tuple[StepSchema, ...]) -> dict[str, Any]:
    """The fields the kinds of step add to every layer: each kind's key and its settings."""
    fields: dict[str, Any] = {}
    for kind in steps:
        for key, model in ((kind.key, kind.model), *((s.key, s.model) for s in kind.settings)):
            if key in fields or key in Run.model_fields or key in RunMatrix.model_fields:
                raise ValueError(f"step key '{key}' is given twice or names another field")
            fields[key] = (model | None, None)
    return fields


def _with(base: type[M], fields: dict[str, Any], *bases: type[BaseModel]) -> type[M]:
    """`base` with these fields (a subclass: isinstance still holds). Their fields come
    after those of `bases` and before `base`'s own (pydantic orders the fields of a
    class by its MRO, from the last base)."""
    parents: tuple[type[M], ...] = (base, *(cast("type[M]", b) for b in bases))
    return create_model(
        base.__name__, __base__=parents, __module__=__name__, __doc__=base.__doc__, **fields
    )


@cache
def matrix_model(steps: tuple[StepSchema, ...] = STEP_SCHEMAS) -> type[RunMatrix]:
    """The model of a run-matrix file whose defaults, runs and point items may hold these
    kinds of step (each its `StepSchema.key`, and its settings)."""
    # Every layer with the steps' fields right after settle_s and tolerance, as written.
    layer = _with(Overrides, step_fields(steps))
    pose, grid, csv = (_with(m, {}, layer) for m in (PosePoint, GridPoints, CsvPoints))
    item: Any = Annotated[
        Annotated[pose, Tag("<pose>")]
        | Annotated[grid, Tag("<grid>")]
        | Annotated[csv, Tag("<csv>")]
        | Annotated[WaypointItem, Tag("<waypoint>")],
        _POINT_ITEM,
    ]
    points = Annotated[list[item], Field(min_length=1)] | None
    run: Any = _with(Run, {"points": (points, None)}, layer)
    defaults = _with(Defaults, {}, layer)
    return _with(
        RunMatrix, {"defaults": (defaults, defaults()), "runs": (list[run], Field(min_length=1))}
    )


if not TYPE_CHECKING:  # at run time the name is the model with the built-in steps
    RunMatrix = matrix_model()

"""The run-matrix file: a whole wind-tunnel entry as YAML (docs/run-matrix.md).

These models check the shape of the file. Expanding it into points (grids,
CSV trajectories, Mach/pressure lists, repeats) is `schemas.expand`; checking
the points against a rig is the planner's job.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import (
    Discriminator,
    Field,
    ModelWrapValidatorHandler,
    PrivateAttr,
    StrictFloat,
    StrictInt,
    Tag,
    model_validator,
)

from .common import Strict
from .trajectory import TrajectorySpec

NAME_PATTERN = r"^[A-Za-z0-9._-]+$"

# Numbers must be written as numbers: a quoted "0.8" is refused rather than guessed.
Number = StrictFloat | StrictInt
NonNegative = Annotated[Number, Field(ge=0)]
Positive = Annotated[Number, Field(gt=0)]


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


HOST_PORT_PATTERN = r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):[0-9]{1,5}$"
MAX_STEP_TIMEOUT_S = 3600.0


class Step(Strict):
    """A program (or a TCP service) of the tunnel run at a point: the data acquisition
    (`acquire`) or the reading of the tunnel conditions (`conditions`); docs/acquisition.md."""

    command: list[Annotated[str, Field(min_length=1, max_length=4096)]] | None = Field(
        default=None,
        min_length=1,
        max_length=256,
        description="The program and its arguments (no shell); run in the matrix's folder",
    )
    tcp: str | None = Field(
        default=None,
        max_length=300,
        description="HOST:PORT: one JSON line each way",
        json_schema_extra={"pattern": HOST_PORT_PATTERN},
    )
    timeout_s: Annotated[Number, Field(gt=0, le=MAX_STEP_TIMEOUT_S)] = 30.0
    when: Literal["every-attempt", "accepted-only"] = "every-attempt"
    attach: bool = Field(default=False, description="Attach the files the reply names to the log")

    @model_validator(mode="after")
    def _one_way(self) -> Step:
        if (self.command is None) == (self.tcp is None):
            raise ValueError("give exactly one of 'command' (a program) or 'tcp' (HOST:PORT)")
        if self.tcp is not None and not re.match(HOST_PORT_PATTERN, self.tcp):
            raise ValueError(f"tcp: expected HOST:PORT (e.g. daq-host:7600), got '{self.tcp}'")
        if self.tcp is not None and not 0 < int(self.tcp.rsplit(":", 1)[1]) < 65536:
            raise ValueError(f"tcp: port of '{self.tcp}' is not 1 to 65535")
        return self


class ConditionsTolerance(Strict):
    """How far the tunnel's measured conditions may be from the requested ones."""

    mach: Positive | None = None
    pressure_bar: Positive | None = None


class Overrides(Strict):
    """Settings that the campaign defaults give and any run or point may override."""

    settle_s: NonNegative | None = None
    tolerance: Tolerance | None = None
    acquire: Step | None = None
    conditions: Step | None = None
    conditions_tolerance: ConditionsTolerance | None = None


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
    return "<pose>"


PointItem = Annotated[
    Annotated[PosePoint, Tag("<pose>")]
    | Annotated[GridPoints, Tag("<grid>")]
    | Annotated[CsvPoints, Tag("<csv>")],
    Discriminator(
        _point_kind,
        custom_error_type="point_item",
        custom_error_message="expected a point {x_mm, y_mm, alpha_deg}, a {grid: ...} "
        "or a {csv: FILE}",
    ),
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


class RunMatrix(Strict):
    """A run-matrix file as written on disk."""

    campaign: str = Field(pattern=NAME_PATTERN, max_length=100)
    rig: str | None = Field(
        default=None, description="Built-in rig name or path relative to this file"
    )
    defaults: Defaults = Defaults()
    runs: list[Run] = Field(min_length=1)

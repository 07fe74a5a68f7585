"""The steps a point runs once it is settled, as a run matrix writes them (docs/acquisition.md).

Each kind of step is one `StepSchema` in `STEP_SCHEMAS`: its YAML key, its model
(the transport fields every step shares, `Step`, plus any of its own), its place
in the order a point runs its steps, and the settings it reads beside it (the
`conditions` step's `conditions_tolerance`). The run matrix's models
(`schemas.matrix.matrix_model`) and the expansion into points (`schemas.expand`)
learn the kinds from this table; the runtime half of each kind (what it does at
a point, its log channels, its analysis columns) is `campaign.steps`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Annotated, Generic, Literal, TypeVar

from pydantic import BaseModel, Field, model_validator

from .common import Number, Positive, Strict

HOST_PORT_PATTERN = r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):[0-9]{1,5}$"
MAX_STEP_TIMEOUT_S = 3600.0
DEFAULT_CONDITIONS_MACH = 0.005
DEFAULT_CONDITIONS_PRESSURE_BAR = 0.01

S = TypeVar("S", bound=BaseModel, covariant=True)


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
    files_in: str | None = Field(
        default=None,
        min_length=1,
        max_length=4096,
        description="The folder the files a reply names must be in (default: the matrix's "
        "folder); relative to the matrix's folder",
    )

    @model_validator(mode="after")
    def _one_way(self) -> Step:
        if (self.command is None) == (self.tcp is None):
            raise ValueError("give exactly one of 'command' (a program) or 'tcp' (HOST:PORT)")
        if self.tcp is not None and not re.match(HOST_PORT_PATTERN, self.tcp):
            raise ValueError(f"tcp: expected HOST:PORT (e.g. daq-host:7600), got '{self.tcp}'")
        if self.tcp is not None and not 0 < int(self.tcp.rsplit(":", 1)[1]) < 65536:
            raise ValueError(f"tcp: port of '{self.tcp}' is not 1 to 65535")
        return self


MAX_LIMITS = 1000  # as many as a reply may hold values


class ValueLimit(Strict):
    """The range one named value of the `acquire` reply must fall in (OpenHTF's
    measurement limits): `min`, `max` or both; `stop: true` for a value that must stop
    the campaign at once (a balance overload)."""

    min: Number | None = None
    max: Number | None = None
    stop: bool = Field(
        default=False,
        description="Outside the range: stop the campaign at once, the rig held (--yes aborts)",
    )

    @model_validator(mode="after")
    def _a_range(self) -> ValueLimit:
        if self.min is None and self.max is None:
            raise ValueError("give min, max or both")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"min ({self.min:g}) must not exceed max ({self.max:g})")
        return self

    def problem(self, name: str, value: float | None) -> str:
        """'' when the value is within the range, else what is wrong, in one phrase."""
        if value is None:
            return f"{name}: not in the reply (limited to {self.range_text()})"
        if self.min is not None and value < self.min:
            return f"{name} {value:g} below its minimum {self.min:g}"
        if self.max is not None and value > self.max:
            return f"{name} {value:g} above its maximum {self.max:g}"
        return ""

    def range_text(self) -> str:
        """`-5 to 5`, `at least -5`, `at most 5`: the range in words, for one line."""
        if self.min is None:
            return f"at most {self.max:g}"
        if self.max is None:
            return f"at least {self.min:g}"
        return f"{self.min:g} to {self.max:g}"


class AcquireStep(Step):
    """The `acquire` step: the transport's fields, and limits on the values it returns."""

    limits: dict[Annotated[str, Field(min_length=1, max_length=100)], ValueLimit] | None = Field(
        default=None,
        max_length=MAX_LIMITS,
        description="Named values of the reply and the range each must fall in; a value "
        "outside it makes the point a failed one the operator decides on",
    )


class ConditionsTolerance(Strict):
    """How far the tunnel's measured conditions may be from the requested ones."""

    mach: Positive | None = None
    pressure_bar: Positive | None = None


@dataclass(frozen=True)
class StepSetting(Generic[S]):
    """A key a kind of step reads beside its own (`conditions_tolerance`): inherited field
    by field, from the defaults to a run to a point item, the innermost set field winning
    (a field that holds a whole table, such as a RootModel's, is replaced whole)."""

    key: str
    model: type[S]
    default: S  # every field set: what applies where no layer sets it


@dataclass(frozen=True)
class StepSchema:
    """The run-matrix half of one kind of step (its runtime half: campaign.steps)."""

    key: str  # its YAML key in `defaults`, a run or a point item; also the kind's name
    order: int  # at a settled point the steps run by increasing order
    model: type[Step] = Step  # `Step`, or a subclass with the kind's own fields
    settings: tuple[StepSetting[BaseModel], ...] = ()


CONDITIONS_TOLERANCE: StepSetting[ConditionsTolerance] = StepSetting(
    "conditions_tolerance",
    ConditionsTolerance,
    ConditionsTolerance(mach=DEFAULT_CONDITIONS_MACH, pressure_bar=DEFAULT_CONDITIONS_PRESSURE_BAR),
)

ACQUIRE = StepSchema("acquire", order=20, model=AcquireStep)
# The external instrument's reading of the model pose (cts calibrate geometry): first, the
# moment the point is settled.
INSTRUMENT = StepSchema("instrument", order=5)
CONDITIONS = StepSchema(
    "conditions",
    order=10,  # the conditions are read before the data is taken
    settings=(CONDITIONS_TOLERANCE,),
)

# Every kind of step a run matrix may hold, in the order its keys are documented.
STEP_SCHEMAS: tuple[StepSchema, ...] = (ACQUIRE, CONDITIONS, INSTRUMENT)

"""Building blocks shared by the file formats."""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, model_validator

from cts_core.rig import TunnelTimes

# Numbers must be written as numbers: a quoted "0.8" is refused rather than guessed.
Number = StrictFloat | StrictInt
NonNegative = Annotated[Number, Field(ge=0)]
Positive = Annotated[Number, Field(gt=0)]


class Strict(BaseModel):
    """Refuse unknown keys (a typo must never be ignored) and NaN or infinities."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class RangeSpec(Strict):
    min: float
    max: float

    @model_validator(mode="after")
    def _ordered(self) -> RangeSpec:
        if self.min > self.max:
            raise ValueError(f"min ({self.min:g}) must not exceed max ({self.max:g})")
        return self


class TunnelTimesSpec(Strict):
    """The tunnel's times for the entry's estimate, in seconds (rig file `tunnel.times`,
    run matrix `tunnel_times`); a field left out is inherited: the matrix's from the rig
    file's, the rig file's from 0."""

    mach_change_s: NonNegative | None = Field(
        default=None, description="Bringing the tunnel to a new Mach number"
    )
    pressure_change_s: NonNegative | None = Field(
        default=None, description="Bringing the tunnel to a new pressure"
    )
    theta_change_s: NonNegative | None = Field(
        default=None, description="Stopping the tunnel, changing the sting tip, starting again"
    )
    acquisition_s: NonNegative | None = Field(
        default=None, description="One data acquisition at a point (where `acquire` is given)"
    )

    def over(self, base: TunnelTimes) -> TunnelTimes:
        """`base` with every field this spec gives replaced."""
        given = {k: float(v) for k, v in self.model_dump().items() if v is not None}
        return replace(base, **given)

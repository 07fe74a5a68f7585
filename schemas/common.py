"""Building blocks shared by the file formats."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, model_validator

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

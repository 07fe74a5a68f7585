"""The rig file's calibration record: what `cts calibrate` measured, when, from which logs.

A rig file without `calibration:` (the built-in `ttp`) is ASSUMED throughout:
the runner says so in its banner and its log. `cts calibrate pots` writes
`calibration.pots`, `cts calibrate geometry` writes `calibration.geometry`
(docs/rig-file.md, "The calibration record"); the numbers the pose's
uncertainty needs become a `cts_core.record.Calibration`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from cts_core.record import FIT_NAMES, FRAME_NAMES, PARAM_NAMES, Calibration, GeometryCovariance

from .common import Strict


class AxisValues(Strict):
    """One number per potentiometer; an axis not calibrated is left out."""

    dx: float | None = Field(default=None, ge=0)
    dyf: float | None = Field(default=None, ge=0)
    dym: float | None = Field(default=None, ge=0)

    def values(self) -> tuple[float | None, float | None, float | None]:
        return (self.dx, self.dyf, self.dym)


class PotsRecordSpec(Strict):
    when: str = Field(min_length=1, description="ISO 8601 date and time of the sweep")
    logs: list[str] = Field(default_factory=list, description="The sweep's MCAP log(s)")
    noise_counts: AxisValues = Field(description="One sample's sigma at rest, counts")
    inl_rms_counts: AxisValues = Field(description="The straight line's residual RMS, counts")
    residual_counts: AxisValues = Field(
        default_factory=AxisValues, description="What the linearity table leaves, counts"
    )


class PositionAlpha(Strict):
    position_mm: float = Field(ge=0)
    alpha_deg: float = Field(ge=0)


class TransformSpec(Strict):
    """The instrument's frame in the model frame's terms: instrument = R(rotation) model +
    (x_mm, y_mm); alpha_instrument = alpha + rotation."""

    x_mm: float
    y_mm: float
    rotation_deg: float
    se_x_mm: float = Field(ge=0)
    se_y_mm: float = Field(ge=0)
    se_rotation_deg: float = Field(ge=0)


class ReferenceSpec(Strict):
    """A reference mark: where the instrument read it, where it is in the model frame (mm),
    and the reading's standard uncertainty."""

    instrument_mm: tuple[float, float]
    model_mm: tuple[float, float]
    sigma_mm: float = Field(gt=0)


class GeometryRecordSpec(Strict):
    when: str = Field(min_length=1)
    logs: list[str] = Field(default_factory=list, description="The logs or CSV measured")
    frame: Literal["instrument", "model"]
    points: int = Field(ge=1)
    sigma: PositionAlpha = Field(description="The instrument's noise: the fit's weights")
    rms_after: PositionAlpha = Field(description="The measurements' residual RMS after")
    origin_measured: bool = Field(
        description="False when the movers' absolute zero could not be told from the frame"
    )
    transform: TransformSpec | None = None
    references: list[ReferenceSpec] = Field(
        default_factory=list, description="The marks that tied the frame's offset"
    )
    held: list[str] = Field(default_factory=list)
    parameters: list[str] = Field(description="The fitted parameters, the covariance's order")
    covariance: list[list[float]] = Field(description="Of the fitted parameters, mm and deg")

    @model_validator(mode="after")
    def _consistent(self) -> GeometryRecordSpec:
        unknown = [p for p in self.parameters if p not in PARAM_NAMES]
        unknown += [p for p in self.held if p not in (*FIT_NAMES, *FRAME_NAMES)]
        if unknown:
            raise ValueError(f"unknown parameters {unknown} (known: {', '.join(FIT_NAMES)})")
        if self.references and self.frame == "model":
            raise ValueError("references tie an instrument's own frame: not with frame 'model'")
        if (self.transform is None) != (self.frame == "model"):
            raise ValueError("a transform is given exactly when frame is 'instrument'")
        self.to_covariance()  # raises ValueError: shape, symmetry, definiteness
        return self

    def to_covariance(self) -> GeometryCovariance:
        return GeometryCovariance(
            tuple(self.parameters), tuple(tuple(row) for row in self.covariance)
        )


class CalibrationSpec(Strict):
    pots: PotsRecordSpec | None = None
    geometry: GeometryRecordSpec | None = None

    def to_calibration(self) -> Calibration:
        pots = self.pots
        return Calibration(
            pot_noise_counts=None if pots is None else pots.noise_counts.values(),
            pot_inl_counts=None if pots is None else pots.inl_rms_counts.values(),
            geometry=None if self.geometry is None else self.geometry.to_covariance(),
            origin_measured=self.geometry is None or self.geometry.origin_measured,
        )

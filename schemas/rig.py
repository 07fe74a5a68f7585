"""The rig file: a CTS's geometry, movers, limits and tunnel ranges (docs/rig-file.md)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, PositiveFloat, PositiveInt, field_validator, model_validator

from cts_core.geometry import CtsGeometry
from cts_core.limits import Range
from cts_core.pot import Linearity, linearity_problem
from cts_core.rig import Axes, AxisConfig, PotCalibration, Rig, TunnelTimes
from cts_core.scene import AccessHole, CollisionModel, FixedBody, SectionWalls, StingShape
from cts_core.shapes import BodyOfRevolution, PolygonOutline, Shape

from .common import RangeSpec, Strict, TunnelTimesSpec
from .files import MAX_YAML_BYTES, FileRefused, read_bounded_text
from .rig_cache import BUILTIN_DIR as BUILTIN_DIR
from .rig_cache import NAME, resolve_rig_path
from .rig_cache import builtin_rigs as builtin_rigs
from .rig_record import CalibrationSpec
from .source import Problem, SourceError, load_yaml
from .validation import validate_doc


class GeometrySpec(Strict):
    support_length_mm: PositiveFloat
    p02_offset_x_mm: float
    p02_offset_y_mm: float
    sting_sx_mm: float
    sting_sy_mm: float
    sting_tip_mm: PositiveFloat
    theta_offset_deg: float = Field(
        default=0.0,
        description="Sting tip mounting error: the angle mounted is theta + this (calibrated)",
    )


class LinearitySpec(Strict):
    """A potentiometer's INL correction table (cts calibrate pots; docs/rig-file.md)."""

    counts: list[float] = Field(min_length=2, description="Raw counts, strictly increasing")
    inl_counts: list[float] = Field(description="Raw minus the straight line at each knot")
    residual_counts: float = Field(
        default=0.0, ge=0, description="Standard uncertainty left after correction, counts"
    )
    uncorrected_counts: float = Field(
        default=0.0, ge=0, description="Standard uncertainty outside the table, counts"
    )

    @model_validator(mode="after")
    def _usable(self) -> LinearitySpec:
        problem = linearity_problem(
            self.counts, self.inl_counts, self.residual_counts, self.uncorrected_counts
        )
        if problem:
            raise ValueError(problem)
        return self

    def to_linearity(self) -> Linearity:
        return Linearity(
            tuple(self.counts),
            tuple(self.inl_counts),
            self.residual_counts,
            self.uncorrected_counts,
        )


class PotSpec(Strict):
    counts_at_zero: float
    counts_per_mm: float = Field(
        description="Nonzero; negative when the counts fall as the mover advances"
    )
    adc_bits: PositiveInt = Field(le=32)
    linearity: LinearitySpec | None = None

    @field_validator("counts_per_mm")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0:
            raise ValueError("must not be zero")
        return value

    @model_validator(mode="after")
    def _table_in_range(self) -> PotSpec:
        if self.linearity is not None:
            full_scale = (1 << self.adc_bits) - 1
            lo, hi = self.linearity.counts[0], self.linearity.counts[-1]
            if lo < 0 or hi > full_scale:
                raise ValueError(
                    f"the linearity table's counts {lo:g}..{hi:g} leave the "
                    f"{self.adc_bits}-bit ADC's range 0..{full_scale}"
                )
        return self

    def to_calibration(self) -> PotCalibration:
        return PotCalibration(
            self.counts_at_zero,
            self.counts_per_mm,
            self.adc_bits,
            None if self.linearity is None else self.linearity.to_linearity(),
        )


class AxisSpec(Strict):
    stroke_mm: RangeSpec
    steps_per_mm: PositiveFloat
    max_speed_mm_s: PositiveFloat
    max_accel_mm_s2: PositiveFloat
    backlash_mm: float = Field(ge=0)
    pot: PotSpec


class AxesSpec(Strict):
    dx: AxisSpec
    dyf: AxisSpec
    dym: AxisSpec


class TunnelSpec(Strict):
    mach: RangeSpec
    pressure_bar: RangeSpec
    times: TunnelTimesSpec = TunnelTimesSpec()  # for the entry's time estimate


class SectionSpec(Strict):
    floor_y_mm: float = Field(description="Lower wall's surface, model frame")
    height_mm: PositiveFloat
    upstream_x_mm: float = Field(description="Where the section starts (drawing only)")
    length_mm: PositiveFloat
    upper_wall_thickness_mm: PositiveFloat


class AccessHoleSpec(Strict):
    x_min_mm: float
    x_max_mm: float

    @model_validator(mode="after")
    def _ordered(self) -> AccessHoleSpec:
        if not self.x_min_mm < self.x_max_mm:
            raise ValueError("x_min_mm must be below x_max_mm")
        return self


class StingSpec(Strict):
    diameter_mm: PositiveFloat
    tip_diameter_mm: PositiveFloat


class RevolutionSpec(Strict):
    nose_x_mm: float
    axis_y_mm: float = 0.0
    length_mm: PositiveFloat
    nose_length_mm: float = Field(ge=0)
    diameter_mm: PositiveFloat

    @model_validator(mode="after")
    def _shape(self) -> RevolutionSpec:
        # The same rule as cts_core.shapes.BodyOfRevolution, here to get a line number.
        BodyOfRevolution(**self.model_dump())
        return self


class OutlineSpec(Strict):
    """Exactly one of a body of revolution or a polygon."""

    body_of_revolution: RevolutionSpec | None = None
    polygon_mm: list[tuple[float, float]] | None = Field(default=None, min_length=3)

    @model_validator(mode="after")
    def _one_shape(self) -> OutlineSpec:
        if (self.body_of_revolution is None) == (self.polygon_mm is None):
            raise ValueError("give exactly one of body_of_revolution or polygon_mm")
        return self

    def to_shape(self) -> Shape:
        if self.polygon_mm is not None:
            return PolygonOutline(tuple((x, y) for x, y in self.polygon_mm))
        assert self.body_of_revolution is not None  # one of the two: _one_shape
        return BodyOfRevolution(**self.body_of_revolution.model_dump())


class ParentPartSpec(OutlineSpec):
    name: str = Field(min_length=1)


class CollisionSpec(Strict):
    margin_mm: PositiveFloat
    section: SectionSpec
    access_hole: AccessHoleSpec
    sting: StingSpec
    store: OutlineSpec
    parent: list[ParentPartSpec] = Field(default_factory=list)

    def to_model(self) -> CollisionModel:
        return CollisionModel(
            margin_mm=self.margin_mm,
            section=SectionWalls(**self.section.model_dump()),
            access_hole=AccessHole(**self.access_hole.model_dump()),
            sting=StingShape(**self.sting.model_dump()),
            store=self.store.to_shape(),
            parent=tuple(FixedBody(p.name, p.to_shape()) for p in self.parent),
        )


class ParkSpec(Strict):
    """Mover positions where the model waits between runs; default all zero."""

    dx_mm: float = 0.0
    dyf_mm: float = 0.0
    dym_mm: float = 0.0


class RigFile(Strict):
    """A rig file as written on disk."""

    name: str = Field(pattern=NAME.pattern)
    description: str = ""
    geometry: GeometrySpec
    theta_deg: RangeSpec
    mobile_rail_travel_mm: PositiveFloat
    axes: AxesSpec
    tunnel: TunnelSpec
    # Optional so that a kinematics-only rig still loads; without it nothing
    # may move (cts_core.scene.scene_for refuses).
    collision: CollisionSpec | None = None
    park: ParkSpec = ParkSpec()
    # What cts calibrate measured (schemas.rig_record); absent: the calibration is ASSUMED.
    calibration: CalibrationSpec | None = None

    def to_rig(self) -> Rig:
        def axis(spec: AxisSpec) -> AxisConfig:
            return AxisConfig(
                stroke_mm=Range(spec.stroke_mm.min, spec.stroke_mm.max),
                steps_per_mm=spec.steps_per_mm,
                max_speed_mm_s=spec.max_speed_mm_s,
                max_accel_mm_s2=spec.max_accel_mm_s2,
                backlash_mm=spec.backlash_mm,
                pot=spec.pot.to_calibration(),
            )

        return Rig(
            name=self.name,
            description=self.description,
            geometry=CtsGeometry(**self.geometry.model_dump()),
            axes=Axes(dx=axis(self.axes.dx), dyf=axis(self.axes.dyf), dym=axis(self.axes.dym)),
            theta_deg=Range(self.theta_deg.min, self.theta_deg.max),
            mobile_rail_travel_mm=self.mobile_rail_travel_mm,
            mach=Range(self.tunnel.mach.min, self.tunnel.mach.max),
            pressure_bar=Range(self.tunnel.pressure_bar.min, self.tunnel.pressure_bar.max),
            collision=None if self.collision is None else self.collision.to_model(),
            park_mm=(self.park.dx_mm, self.park.dyf_mm, self.park.dym_mm),
            calibration=None if self.calibration is None else self.calibration.to_calibration(),
            tunnel_times=self.tunnel.times.over(TunnelTimes()),
        )


def load_rig_file(name_or_path: str, base_dir: Path | None = None) -> tuple[RigFile, Path, str]:
    """The validated rig file, where it was read from, and its exact text.

    Raises SourceError (with FILE:LINE:COLUMN problems) for anything wrong.
    """
    path = resolve_rig_path(name_or_path, base_dir)
    try:
        text = read_bounded_text(path, MAX_YAML_BYTES)
    except FileRefused as exc:
        raise SourceError([Problem(str(path), 0, 0, f"rig file {exc}")]) from None
    except FileNotFoundError:
        known = ", ".join(builtin_rigs())
        raise SourceError(
            [Problem(str(path), 0, 0, f"no such rig file (built-in rigs: {known})")]
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SourceError([Problem(str(path), 0, 0, f"cannot read rig file: {exc}")]) from None
    doc = load_yaml(text, str(path))
    spec = validate_doc(RigFile, doc)
    try:
        spec.to_rig()
    except ValueError as exc:
        raise SourceError([Problem(str(path), 0, 0, f"inconsistent rig: {exc}")]) from None
    return spec, path, text


def load_rig(name_or_path: str, base_dir: Path | None = None) -> Rig:
    """The rig named by `--rig NAME|PATH`."""
    spec, _, _ = load_rig_file(name_or_path, base_dir)
    return spec.to_rig()

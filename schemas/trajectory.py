"""The `trajectory:` of a run: a captive trajectory flown from the loads measured on the
store (docs/trajectory.md). These models check its shape; `schemas.expand` turns it
into the pure values of `cts_core.trajectory`."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, StrictFloat, StrictInt, model_validator

from cts_core.trajectory.balance import FORCE_UNITS_N, MOMENT_UNITS_NM
from cts_core.trajectory.integrator import METHODS

from .common import Strict

Number = StrictFloat | StrictInt
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]

MAX_TRAJECTORY_EVALUATIONS = 100_000  # rig poses of one trajectory (as MAX_POINTS a matrix)
MAX_EJECTOR_ROWS = 1000


class StartPose(Strict):
    """The carriage pose: the store in the pylon position, in the model frame."""

    x_mm: Number
    y_mm: Number
    alpha_deg: Number


class StoreSpec(Strict):
    """The full-scale store."""

    mass_kg: Positive
    pitch_inertia_kg_m2: Positive = Field(description="About the centre of gravity")
    cg_forward_m: Number = Field(
        default=0.0, description="Centre of gravity ahead of the balance centre P_M (body axis)"
    )
    cg_up_m: Number = Field(default=0.0, description="Centre of gravity above P_M (body normal)")
    reference_area_m2: Positive
    reference_length_m: Positive


class FlightSpec(Strict):
    """The full-scale flight at the run's Mach number: an altitude (standard atmosphere),
    or the dynamic pressure and the speed; and the parent's attitude."""

    altitude_m: Annotated[Number, Field(ge=0, le=32_000)] | None = None
    dynamic_pressure_pa: Positive | None = None
    speed_m_s: Positive | None = None
    parent_pitch_deg: Annotated[Number, Field(ge=-90, le=90)] = Field(
        default=0.0, description="The parent's pitch attitude above the horizon"
    )
    parent_alpha_deg: Annotated[Number, Field(ge=-90, le=90)] = Field(
        default=0.0, description="The parent's incidence: its axis above the free stream"
    )

    @model_validator(mode="after")
    def _one_way(self) -> FlightSpec:
        by_q = self.dynamic_pressure_pa is not None or self.speed_m_s is not None
        if self.altitude_m is not None and by_q:
            raise ValueError("give altitude_m, or dynamic_pressure_pa and speed_m_s, not both")
        if self.altitude_m is None and (self.dynamic_pressure_pa is None or self.speed_m_s is None):
            raise ValueError("give altitude_m, or both dynamic_pressure_pa and speed_m_s")
        return self


class EjectorRow(Strict):
    stroke_m: NonNegative | None = None
    t_s: NonNegative | None = None
    force_N: Number
    moment_Nm: Number = 0.0

    @model_validator(mode="after")
    def _one_abscissa(self) -> EjectorRow:
        if (self.stroke_m is None) == (self.t_s is None):
            raise ValueError("give exactly one of stroke_m or t_s")
        return self


class EjectorSpec(Strict):
    """Force (away from the parent) and moment (nose-up, about the cg) against the stroke
    or against time, interpolated linearly; zero past the stroke and past the table."""

    against: Literal["stroke", "time"]
    stroke_m: Positive
    table: list[EjectorRow] = Field(min_length=1, max_length=MAX_EJECTOR_ROWS)


class DampingSpec(Strict):
    """Per radian of q l / (2 V), q nose-up; C_mq nose-up positive (damping is negative),
    C_Nq up positive; about the centre of gravity."""

    cmq_per_rad: Number = 0.0
    cnq_per_rad: Number = 0.0


def _one_of(kind: str, known: Iterable[str]) -> Callable[[str], str]:
    """A check that a text is one of `known` (cts_core's own table of them)."""
    names = list(known)

    def check(value: str) -> str:
        if value not in names:
            raise ValueError(f"unknown {kind} '{value}' (known: {', '.join(names)})")
        return value

    return check


ForceUnit = Annotated[
    str,
    AfterValidator(_one_of("force unit", FORCE_UNITS_N)),
    Field(json_schema_extra={"enum": list(FORCE_UNITS_N)}),
]
MomentUnit = Annotated[
    str,
    AfterValidator(_one_of("moment unit", MOMENT_UNITS_NM)),
    Field(json_schema_extra={"enum": list(MOMENT_UNITS_NM)}),
]
MethodName = Annotated[
    str,
    AfterValidator(_one_of("integration method", METHODS)),
    Field(json_schema_extra={"enum": list(METHODS)}),
]
ValueName = Annotated[str, Field(min_length=1, max_length=100)]


class NormalChannel(Strict):
    value: ValueName
    unit: ForceUnit
    positive: Literal["up", "down"]


class AxialChannel(Strict):
    value: ValueName
    unit: ForceUnit
    positive: Literal["aft", "forward"]


class MomentChannel(Strict):
    value: ValueName
    unit: MomentUnit
    positive: Literal["nose-up", "nose-down"]


class BalanceSpec(Strict):
    """Which values of the `acquire` reply are the balance's loads: body axes at the
    balance centre P_M, their unit and their positive direction."""

    normal_force: NormalChannel
    axial_force: AxialChannel
    pitching_moment: MomentChannel


class IntegrationSpec(Strict):
    dt_s: Positive = Field(description="The time step, full-scale seconds")
    method: MethodName = "rk4"


class EndSpec(Strict):
    time_s: Positive = Field(description="Full-scale time at which the trajectory ends")
    distance_m: Positive | None = Field(
        default=None, description="The centre of gravity's distance from its carriage position"
    )
    pitch_limit_deg: Annotated[Number, Field(gt=0, le=180)] | None = None
    margin_mm: NonNegative = Field(
        default=0.0,
        description="Kept beyond the rig's collision margin and inside its workspace",
    )


class TrajectorySpec(Strict):
    """A captive trajectory: the store released from its carriage pose and flown, step by
    step, from the loads the balance measures."""

    start: StartPose
    scale: Annotated[Number, Field(gt=0, le=1)] = Field(
        description="Model length over full-scale length (1:20 is 0.05)"
    )
    store: StoreSpec
    flight: FlightSpec
    tunnel_pressure: Literal["static", "total"] = Field(
        default="static",
        description="What the run's pressure_bar (and the conditions step's) is",
    )
    ejector: EjectorSpec | None = None
    damping: DampingSpec = DampingSpec()
    balance: BalanceSpec
    integration: IntegrationSpec
    end: EndSpec
    prediction: str | None = Field(
        default=None,
        min_length=1,
        description="An offline prediction: CSV of t_s, x_m, z_m, theta_deg, relative to this file",
    )

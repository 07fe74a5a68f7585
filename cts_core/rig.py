"""A rig: geometry, movers, limits and tunnel ranges as one immutable value.

Files are read by `schemas.rig`; this module knows nothing of YAML.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

from .errors import KinematicsError, LimitError
from .geometry import CtsGeometry
from .kinematics import AXIS_NAMES as AXIS_NAMES  # re-exported: the drivers read it here
from .kinematics import Movers, Movers3, Pose, forward, inverse
from .limits import Range, Workspace, check_movers_one, first_refusal
from .pot import PotCalibration as PotCalibration  # re-exported: the rig's potentiometers
from .record import Calibration
from .scene import CollisionModel
from .steps import StepsPerMm, StepTargets, to_steps

if TYPE_CHECKING:
    from .scene import CollisionModel


@dataclass(frozen=True)
class AxisConfig:
    """One mover: stroke, step scale and motion limits."""

    stroke_mm: Range
    steps_per_mm: float
    max_speed_mm_s: float
    max_accel_mm_s2: float
    backlash_mm: float
    pot: PotCalibration


def _check_pot_covers_stroke(name: str, axis: AxisConfig) -> None:
    """A potentiometer that saturates inside the stroke reads a wrong position there,
    which the runner would take for a stall (or worse, believe)."""
    full_scale = (1 << axis.pot.adc_bits) - 1
    for end in (axis.stroke_mm.min, axis.stroke_mm.max):
        counts = axis.pot.mm_to_counts(end)
        if not 0 <= counts <= full_scale:
            raise ValueError(
                f"{name} potentiometer reads {counts:.0f} counts at the stroke end {end:g} mm, "
                f"outside its {axis.pot.adc_bits}-bit ADC range 0..{full_scale}"
            )


@dataclass(frozen=True)
class Axes:
    dx: AxisConfig
    dyf: AxisConfig
    dym: AxisConfig

    def __iter__(self) -> Iterator[AxisConfig]:
        """The movers in the order of AXIS_NAMES."""
        return iter((self.dx, self.dyf, self.dym))


@dataclass(frozen=True)
class TunnelTimes:
    """How long the tunnel keeps the CTS waiting, in seconds: bringing it to a new Mach
    number, to a new pressure, changing the sting tip (the tunnel stopped, the tip
    changed, the tunnel started again), and one data acquisition at a point."""

    mach_change_s: float = 0.0
    pressure_change_s: float = 0.0
    theta_change_s: float = 0.0
    acquisition_s: float = 0.0


@dataclass(frozen=True)
class Rig:
    name: str
    geometry: CtsGeometry
    axes: Axes
    theta_deg: Range
    mobile_rail_travel_mm: float
    mach: Range
    pressure_bar: Range
    description: str = ""
    # The software collision envelope; None only for a rig file without a
    # `collision:` section, on which `cts_core.scene.scene_for` refuses to plan.
    collision: CollisionModel | None = None
    # Where the movers wait while the tunnel is set up and the sting tip is
    # changed: every plan starts and ends there and passes there to change theta.
    park_mm: Movers3 = (0.0, 0.0, 0.0)
    # The rig file's calibration record (cts calibrate): what the pose's uncertainty needs
    # (cts_core.uncertainty). None: nothing was measured, the calibration is ASSUMED.
    calibration: Calibration | None = None
    # The tunnel's own times, for the entry's time estimate (a matrix may override them).
    tunnel_times: TunnelTimes = TunnelTimes()

    def __post_init__(self) -> None:
        refusal = first_refusal(self.workspace, *self.park_mm, self.theta_deg.min)
        if refusal is not None and refusal.limit != "theta_range":
            raise ValueError(f"park position: {refusal.reason}")
        for name, axis in zip(AXIS_NAMES, self.axes, strict=True):
            _check_pot_covers_stroke(name, axis)

    @cached_property  # a frozen value: built once, not on every check
    def workspace(self) -> Workspace:
        return Workspace(
            dx_mm=self.axes.dx.stroke_mm,
            dyf_mm=self.axes.dyf.stroke_mm,
            dym_mm=self.axes.dym.stroke_mm,
            theta_deg=self.theta_deg,
            mobile_rail_travel_mm=self.mobile_rail_travel_mm,
            support_length_mm=self.geometry.support_length_mm,
        )

    @cached_property
    def speed_limits_mm_s(self) -> Movers3:
        """Each mover's speed limit, (dx, dyf, dym)."""
        a = self.axes
        return (a.dx.max_speed_mm_s, a.dyf.max_speed_mm_s, a.dym.max_speed_mm_s)

    @cached_property
    def accel_limits_mm_s2(self) -> Movers3:
        """Each mover's acceleration limit, (dx, dyf, dym)."""
        a = self.axes
        return (a.dx.max_accel_mm_s2, a.dyf.max_accel_mm_s2, a.dym.max_accel_mm_s2)

    @cached_property
    def steps_per_mm(self) -> StepsPerMm:
        return StepsPerMm(*(axis.steps_per_mm for axis in self.axes))


def solve_pose(
    rig: Rig, x_mm: float, y_mm: float, alpha_deg: float, theta_deg: float
) -> tuple[Movers, StepTargets]:
    """Inverse kinematics for one pose with every workspace limit; raises LimitError."""
    try:
        movers = inverse(x_mm, y_mm, alpha_deg, theta_deg, rig.geometry)
    except KinematicsError as exc:
        raise LimitError("support_reach", exc.reason) from None
    # Scalar input gives scalar movers; float() says so to the type checker.
    dx, dyf, dym = float(movers.dx_mm), float(movers.dyf_mm), float(movers.dym_mm)
    check_movers_one(rig.workspace, dx, dyf, dym, theta_deg)
    return movers, to_steps(movers, rig.steps_per_mm)


def solve_movers(rig: Rig, dx_mm: float, dyf_mm: float, dym_mm: float, theta_deg: float) -> Pose:
    """Forward kinematics for one set of movers with every workspace limit; raises LimitError."""
    check_movers_one(rig.workspace, dx_mm, dyf_mm, dym_mm, theta_deg)
    return forward(dx_mm, dyf_mm, dym_mm, theta_deg, rig.geometry)

"""Values that cross the hardware boundary: identity, state, faults, switches, status."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from cts_core.kinematics import Movers3
from cts_core.rig import AXIS_NAMES, Rig
from cts_core.steps import StepTargets, achieved_movers


class State(IntEnum):
    """What the device is doing. The numbers are the wire codes of both protocols."""

    UNREFERENCED = 0  # step counts unknown (power-up, after a stall): home first
    REFERENCING = 1  # reading the potentiometers to set the step counts
    IDLE = 2  # referenced, still, ready for a move
    MOVING = 3
    STOPPING = 4  # decelerating along the path after a stop
    FAULT = 5  # stopped on a fault; RESET clears it once the cause is gone
    ESTOP = 6  # stopped by an emergency stop; RESET clears it


class Fault(IntEnum):
    """Why the device stopped. The numbers are the wire codes of both protocols."""

    NONE = 0
    LIMIT = 1  # a limit switch
    PRESENCE = 2  # the presence sensor at the access hole
    STALL = 3  # potentiometer and step count disagree
    HEARTBEAT = 4  # the host went silent
    ESTOP = 5  # emergency stop received
    INTERNAL = 6  # anything else the firmware detects


# Bit order of the switch byte on both wires (docs/serial-protocol.md).
SWITCH_NAMES = ("dx_min", "dx_max", "dyf_min", "dyf_max", "dym_min", "dym_max", "presence")


@dataclass(frozen=True)
class Switches:
    """Limit switches at each stroke end and the presence sensor; True is tripped."""

    dx_min: bool = False
    dx_max: bool = False
    dyf_min: bool = False
    dyf_max: bool = False
    dym_min: bool = False
    dym_max: bool = False
    presence: bool = False

    @property
    def bits(self) -> int:
        return sum(1 << i for i, name in enumerate(SWITCH_NAMES) if getattr(self, name))

    @classmethod
    def from_bits(cls, bits: int) -> Switches:
        return cls(**{name: bool(bits >> i & 1) for i, name in enumerate(SWITCH_NAMES)})

    def tripped(self) -> list[str]:
        return [name for name in SWITCH_NAMES if getattr(self, name)]


@dataclass(frozen=True)
class PotCounts:
    """Raw ADC counts of the three potentiometers."""

    dx: int
    dyf: int
    dym: int

    def as_tuple(self) -> tuple[int, int, int]:
        """The counts in the order of AXIS_NAMES."""
        dx, dyf, dym = (int(getattr(self, name)) for name in AXIS_NAMES)
        return dx, dyf, dym


CONTROLLER = "CONTROLLER"  # the connection whose commands the device executes
OBSERVER = "OBSERVER"  # any other connection: HELLO and STATUS only (and the e-stop)


@dataclass(frozen=True)
class Identity:
    """What the device said in the handshake."""

    device: str  # e.g. "cts-sim"
    firmware_version: str  # e.g. "1.0.0"
    protocol_version: int
    heartbeat_timeout_s: float | None  # the device stops when the host is silent this long
    # The number the next fresh acting command must carry (protocol 2). The default is
    # its power-up value, for a wire that does not carry it.
    next_seq: int = 1
    role: str = CONTROLLER  # this connection's role: CONTROLLER or OBSERVER


@dataclass(frozen=True)
class TimeBase:
    """Which clock a driver's times are on: `now_s()`, `sleep()`, `Status.time_s` and
    every `timeout_s` given to it.

    `source` is "rig" when the driver's clock is the rig's own (the in-process
    simulator, whose clock may run faster than the wall) and "host" when it is
    the host's wall clock (serial and CAN: the device's clock is not on the
    wire). `rig_per_wall` is rig seconds per wall second: 1.0 for hardware and
    the real-time simulator, 10.0 for `sim:10`, `math.inf` for `sim:inf`
    (moves complete as soon as they are waited on).
    """

    source: str  # "rig" or "host"
    rig_per_wall: float

    def __post_init__(self) -> None:
        if self.source not in ("rig", "host"):
            raise ValueError(f"time base source must be 'rig' or 'host', got {self.source!r}")
        if not self.rig_per_wall > 0:
            raise ValueError(f"rig_per_wall must be positive, got {self.rig_per_wall!r}")


@dataclass(frozen=True)
class Status:
    """One status report.

    `steps` are the motor step counts (meaningful once referenced); `pot_counts`
    the raw potentiometers (absolute, always meaningful); `last_seq` the sequence
    number of the last acting command (HOME, MOVE, STOP, RESET) the device
    answered OK (-1 for none since power-up); `time_s` when the host received it,
    on the driver's clock.
    """

    state: State
    steps: StepTargets
    pot_counts: PotCounts
    switches: Switches
    fault: Fault
    fault_axis: str | None
    last_seq: int
    time_s: float
    # The rig's own time since the last move started, stopping when it ended: its motion
    # time as the device reports it. None where the wire does not carry it (serial and
    # CAN): the host then times the move on its own clock.
    move_s: float | None = None

    @property
    def moving(self) -> bool:
        return self.state in (State.MOVING, State.STOPPING, State.REFERENCING)

    def steps_mm(self, rig: Rig) -> Movers3:
        """The step counts in millimetres (dx, dyf, dym)."""
        dx, dyf, dym = achieved_movers(self.steps, rig.steps_per_mm)
        return float(dx), float(dyf), float(dym)  # one status: scalars, never arrays

    def pot_mm(self, rig: Rig) -> Movers3:
        """The potentiometers through the rig file's calibration, mm (dx, dyf, dym)."""
        dx, dyf, dym = (
            axis.pot.counts_to_mm(getattr(self.pot_counts, name))
            for name, axis in zip(AXIS_NAMES, rig.axes, strict=True)
        )
        return dx, dyf, dym


def steps_tuple(target: StepTargets) -> tuple[int, int, int]:
    """A StepTargets as three Python ints (refuses arrays and non-whole values)."""
    values = []
    for name in AXIS_NAMES:
        value = getattr(target, f"{name}_steps")
        if hasattr(value, "ndim") and getattr(value, "ndim", 0) != 0:
            raise TypeError(f"{name}_steps must be one whole number, got an array")
        if isinstance(value, bool) or int(value) != value:
            raise TypeError(f"{name}_steps must be a whole number of steps, got {value!r}")
        values.append(int(value))
    return values[0], values[1], values[2]

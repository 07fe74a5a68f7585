"""The Driver API: what `campaign/` calls, whatever the rig is behind it.

Every backend (`sim`, `serial:`, `can:`) is a `drivers.host.HostDriver` over a
different `Link`, so they behave identically; open one with
`drivers.uri.open_driver(spec, rig)`. Typical use by the campaign runner::

    with open_driver("sim:inf", rig) as drv:      # connected, heartbeat running
        drv.home().wait(HOME_TIMEOUT_S)            # reference on the potentiometers
        op = drv.move_to(movers_to_steps(movers, rig.steps_per_mm))
        while not op.done():                       # or op.wait(move_timeout_s(planned_s))
            st = drv.status()                      # pot_counts, steps, switches...
            drv.sleep(drv.poll_s)                  # on the rig's clock
        drv.sleep(settle_s)

(`HOME_TIMEOUT_S`, `move_timeout_s`: drivers.timeouts, the one place of every timing.)

Errors (drivers.errors): DriverTimeout, LinkLost (HeartbeatLost), CorruptLink,
LimitSwitchTripped, PresenceTripped, Stall, DeviceFault (SequenceOutOfStep,
NotController), MotionAborted, CommandRefused and InvalidTarget (nothing moved),
DriverFailed (latched, nothing sent). After a link failure the host has already
e-stopped the movers, except after NotController: that rig is another host's.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from cts_core.rig import Rig
from cts_core.steps import StepTargets

from .operation import Operation
from .status import Identity, Status, TimeBase
from .timeouts import STOP_TIMEOUT_S


@runtime_checkable
class Driver(Protocol):
    """A connected CTS controller."""

    rig: Rig
    identity: Identity | None
    poll_s: float  # how often a wait asks STATUS, on the driver's clock (drivers.timeouts)

    def connect(self, read_only: bool = False) -> Identity:
        """Open the link and shake hands (identity, protocol version); start the heartbeat.

        `read_only`: to look, never act: an OBSERVER role is accepted, and only read-only
        commands are ever sent (status); every other call raises DriverFailed."""
        ...

    @property
    def read_only(self) -> bool:
        """True when connected with `read_only`."""
        ...

    def status(self) -> Status:
        """One status report: state, step counts, potentiometer counts, switches, fault.

        Cheap (one round trip, well under a millisecond on the simulators) and
        current under motion. Device faults are reported as data here; an
        Operation's wait raises them.
        """
        ...

    def raise_for_fault(self, status: Status) -> None:
        """Raise the typed error for a status in FAULT or ESTOP; return otherwise."""
        ...

    def home(self) -> Operation:
        """Reference the step counts on the potentiometers; required after power-up,
        a stall or an e-stop. Nothing moves."""
        ...

    def move_to(self, target: StepTargets) -> Operation:
        """Start a move to absolute whole-step targets; all three movers follow one
        synchronised profile (a straight line in mover space) and arrive together.

        The caller must have checked the path (workspace, collision) first; the
        host refuses targets outside the strokes (InvalidTarget) and the device
        refuses them again (CommandRefused), so a resent command is harmless.
        """
        ...

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> Status:
        """Controlled stop along the current path; returns once the movers are still."""
        ...

    def estop(self) -> None:
        """Emergency stop on the wire's real-time path (never queued behind a command).

        Sends nothing once the device said another host controls it (NotController)."""
        ...

    def reset_fault(self) -> Status:
        """Clear a device fault or e-stop once its cause is gone."""
        ...

    @property
    def time_base(self) -> TimeBase:
        """Which clock `now_s`, `sleep`, `Status.time_s` and every `timeout_s` are on.

        `TimeBase("rig", scale)` for the in-process simulator (its own clock:
        1.0 for `sim`, 10.0 for `sim:10`, `math.inf` for `sim:inf`);
        `TimeBase("host", 1.0)` over serial and CAN, where the driver times
        with the host's wall clock. Use it to turn rig time into wall time
        (a progress display, a wall-clock deadline) or to tell a log's
        time stamps apart.
        """
        ...

    def now_s(self) -> float:
        """The driver's clock (rig time under `sim:SCALE` and `sim:inf`; see `time_base`)."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Wait on the driver's clock: use it for settle times and sample periods."""
        ...

    def close(self) -> None:
        """Stop any move, stop the heartbeat, close the link. Never raises."""
        ...

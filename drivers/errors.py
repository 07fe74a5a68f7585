"""Typed errors of the hardware boundary.

Every error a driver raises is a `DriverError`; catch the subclasses to act on
the cause. After any of them (except `CommandRefused` and `InvalidTarget`,
which are raised before anything moved) the driver is latched: it refuses
every further command except `estop()` and `close()`, and sends nothing.
"""

from __future__ import annotations


class DriverError(Exception):
    """Base of every failure at the hardware boundary."""


class InvalidDriverSpec(DriverError, ValueError):
    """A `--driver` value that cannot be parsed or opened; nothing was sent."""


class InvalidTarget(DriverError, ValueError):
    """A move target refused by the host before sending it (outside a stroke, not whole steps)."""


class DriverTimeout(DriverError):
    """A command got no valid reply within its timeout and retries, or a wait ran out."""


class LinkLost(DriverError):
    """The link to the device is gone (port closed, device silent); the movers were e-stopped."""


class HeartbeatLost(LinkLost):
    """The device stopped the movers because the host's heartbeat went silent."""


class CorruptLink(DriverError):
    """Replies kept failing their CRC beyond the retries; the movers were e-stopped."""


class DriverFailed(DriverError):
    """The driver is latched after an earlier failure; nothing was sent. Reconnect or reset."""


class CommandRefused(DriverError):
    """The device answered with a negative acknowledgement (not referenced, busy, range...)."""

    def __init__(self, message: str, code: str) -> None:
        self.code = code
        super().__init__(message)


class MotionAborted(DriverError):
    """The move ended short of its target because the host stopped or e-stopped it."""


class MotionFault(DriverError):
    """The device stopped the movers on a fault; `axis` names the mover when one is to blame."""

    def __init__(self, message: str, axis: str | None = None) -> None:
        self.axis = axis
        super().__init__(message)


class LimitSwitchTripped(MotionFault):
    """A mover reached a limit switch at a stroke end."""


class PresenceTripped(MotionFault):
    """The presence sensor at the sting's access hole saw something."""


class Stall(MotionFault):
    """A mover stopped following its motor (potentiometer and step count disagree)."""


class DeviceFault(MotionFault):
    """Any other fault the device reports."""


class SequenceOutOfStep(DeviceFault):
    """The device answered NAK STALE: the host's numbering is out of step with it. Nothing
    of that command was done; the driver is latched (reconnect: HELLO reads NEXT again)."""


class NotController(DeviceFault):
    """The device answered NAK CONTROLLER: another host (or none) holds the controller role.
    Nothing of that command was done; the driver is latched and sends nothing more, not even
    the e-stop: the rig is not this host's to stop."""


# After these no reset helps: nothing more can be sent on the link until it is opened
# again (HELLO), so a campaign asks the operator nothing and stops (campaign.runner).
NEEDS_RECONNECT: tuple[type[DriverError], ...] = (
    LinkLost,
    CorruptLink,
    DriverFailed,
    SequenceOutOfStep,
    NotController,
)

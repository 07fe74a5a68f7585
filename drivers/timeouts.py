"""Every timing of the hardware boundary, in one place: the host's and the device's.

The host's supervision (`HOME_TIMEOUT_S`, `STOP_TIMEOUT_S`, `move_timeout_s`) is
on the driver's clock (`Driver.now_s`, see `Driver.time_base`): rig seconds
under the simulator, wall seconds over serial and CAN. It is the host's
supervision of an operation that has gone wrong, not the rig's safety: the
device's own limit switches, stall detection and heartbeat watchdog stop the
movers without the host.

The wire's timers (the reply timeout, the heartbeat period, the device's line,
pair and idle timeouts) are wall time, whatever the rig's clock: the link is
real even when the simulated rig runs faster. docs/serial-protocol.md and
docs/can-protocol.md state them for firmware authors; the pages' tests check
that they say these values.
"""

from __future__ import annotations

# --- the host's supervision (the driver's clock) ---------------------------------------

# Referencing only reads the potentiometers (nothing moves). The simulator
# finishes in well under a second of rig time (32 samples, 32 ms); real firmware
# reads and filters the potentiometers for a while, seconds rather than minutes
# (its averaging is its own, not known here). 60 s leaves that an order of
# magnitude of margin, so a slow firmware does not fail a campaign, while a
# device hung in REFERENCING is reported within a minute rather than the five
# the campaign used to wait; the CLI's former 10 s left real firmware no margin.
HOME_TIMEOUT_S: float = 60.0

# A controlled stop decelerates along the path: seconds at the rig's accelerations
# (5 mm/s at 20 mm/s² is 0.25 s on the ttp rig). A stop still running after a minute
# is a device that does not stop: the host e-stops it.
STOP_TIMEOUT_S: float = 60.0

# How often the host asks STATUS while it waits on a move or a homing.
POLL_S: float = 0.02


def move_timeout_s(expected_s: float) -> float:
    """How long a move of planned duration `expected_s` may run before the host stops it.

    2 * expected + 10 s. The factor covers a profile slower than planned
    (firmware acceleration limits, a stiff axis) in proportion to the move;
    the constant covers what does not scale with it: the command's round trips
    and retries, the polling period, the deceleration of the controlled stop,
    and a loaded host. A spurious timeout aborts a campaign mid-way while the
    device guards the movers anyway, so the more lenient of the two former
    rules (2t+10 in the campaign, 2t+5 in the CLI) is kept.
    """
    return 2.0 * max(expected_s, 0.0) + 10.0


# --- the wire: the host's side (wall time) ----------------------------------------------

# How long the host waits for a reply before it asks again. Bounded whatever the
# interface's own read timeout (python-can's serial interface blocks 0.1 s a read).
REPLY_TIMEOUT_S: float = 0.25
# Resends of one command after its first attempt, each after a STATUS for an acting one.
RETRIES: int = 3
# The host sends HB (HEARTBEAT) once it has sent nothing for this long.
HEARTBEAT_PERIOD_S: float = 0.1
# A write that does not complete in this long means the port is gone.
WRITE_TIMEOUT_S: float = 1.0
# The e-stop frame waits at most this long for room on a CAN bus (best effort: never raises).
ESTOP_SEND_TIMEOUT_S: float = 0.1

# --- the wire: the device's side (wall time; the simulators keep them) -----------------

# The simulators' watchdog: the device stops the movers when the controller is silent
# this long (announced in HELLO's reply; real firmware announces its own).
WATCHDOG_S: float = 0.5
# Serial: a partial line silent this long is discarded (answered `-- NAK SYNTAX`).
LINE_TIMEOUT_S: float = 0.1
# CAN: a MoveB at most this long after its MoveA completes it.
PAIR_TIMEOUT_S: float = 0.05
# A connection (the CAN bus: the bus) silent this long loses the controller role.
IDLE_TIMEOUT_S: float = 5.0

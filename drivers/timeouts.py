"""How long the host waits for the device before it gives up: one rule for every caller.

Both are on the driver's clock (`Driver.now_s`, see `Driver.time_base`): rig
seconds under the simulator, wall seconds over serial and CAN. They are the
host's supervision of an operation that has gone wrong, not the rig's safety:
the device's own limit switches, stall detection and heartbeat watchdog stop
the movers without the host.
"""

from __future__ import annotations

# Referencing only reads the potentiometers (nothing moves). The simulator
# finishes in well under a second of rig time (32 samples, 32 ms); real firmware
# reads and filters the potentiometers for a while, seconds rather than minutes
# (its averaging is its own, not known here). 60 s leaves that an order of
# magnitude of margin, so a slow firmware does not fail a campaign, while a
# device hung in REFERENCING is reported within a minute rather than the five
# the campaign used to wait; the CLI's former 10 s left real firmware no margin.
HOME_TIMEOUT_S: float = 60.0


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

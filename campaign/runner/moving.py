"""Moving the rig along checked legs, and measuring it once it is settled.

Every leg the session sends goes through the move gate (cts_core.gate) once more,
from the movers' real step counts, right before it is sent: the last line of
defence, which on a clean campaign answers from the route's own checks and never
refuses. Settling samples the potentiometers for the point's `settle_s`; the
measured pose is what `campaign.runner.measurement.evaluate` makes of them.
"""

from __future__ import annotations

import time

from campaign.planning import Leg, PlannedPoint
from campaign.runner.execute import Attempt, Executor, Tally
from campaign.runner.measurement import PointResult, evaluate
from cts_core.gate import MoveGate
from cts_core.rig import Rig


class UnsafeMove(Exception):
    """The route or the safety gate refused a move; nothing was sent."""


class GatedMover:
    """One rig's legs through the gate, and its settled measurements."""

    def __init__(self, *, rig: Rig, executor: Executor, gate: MoveGate) -> None:
        self.rig = rig
        self.executor = executor
        self.gate = gate

    def move(self, leg: Leg, at: Attempt, tally: Tally) -> None:
        """One leg, after the gate's last check from the real step counts; its time goes
        into `tally`. Raises UnsafeMove (nothing sent), or the driver's error."""
        start = self.executor.position_steps()
        check = self.gate.check(start, leg.end_steps, leg.theta_deg)
        if start != leg.start_steps or not check.ok:
            # Never expected on a clean campaign: the route is made from these counts.
            raise UnsafeMove(check.reason or f"the movers are at {start}, not {leg.start_steps}")
        self.executor.move(leg, at, tally)

    def measure(
        self, planned: PlannedPoint, attempt: int, tally: Tally, started_s: float
    ) -> PointResult:
        """Settle for the point's settle_s, sampling, then commanded against measured;
        `started_s`: when the attempt began on the host's monotonic clock."""
        p = planned.point
        at = Attempt(p.run, p.index, attempt, p.theta_deg, planned.movers_mm)
        samples = self.executor.settle(p.settle_s, at)
        wall_s = time.monotonic() - started_s
        return evaluate(self.rig, planned, attempt, samples, tally.move_s, wall_s, p.settle_s)

"""The record of a session's decisions: each one on disk before anything moves again.

Every answer at a point (accepted, repeated, skipped, aborted) is one /cts/point
message written durably (flushed and fsynced), counted in the session's `Outcome`,
and, once final (accepted or skipped), takes the point off what is left to do. A
decision is recorded whole or not at all: no signal cuts it in two, so a decision
logged is never logged again.
"""

from __future__ import annotations

from dataclasses import dataclass

from campaign.decisions import Answer, Decision
from campaign.interrupts import shielded
from campaign.log import POINT, LogFailed, LogWriter, finite_or_none
from campaign.planning import Plan, PlannedPoint
from campaign.runner.execute import Tally
from campaign.runner.measurement import PointResult, commanded_of
from campaign.runner.operator import Operator
from schemas.expand import PointKey


@dataclass
class Outcome:
    """How a session went: its counts, and why it ended if it did not complete."""

    accepted: int = 0
    skipped: int = 0
    repeated: int = 0
    out_of_tolerance_accepted: int = 0
    aborted: bool = False
    refused: bool = False  # the route from where the movers were was unsafe: nothing moved
    reason: str = ""
    log_failed: LogFailed | None = None  # the disk refused a log write: the session stopped
    saved: int = 0  # decisions written durably by this session
    last_saved: str = ""  # the last of them ("R1 point 2: accepted")


class Ledger:
    """The decisions of one session, and the points they leave to do."""

    def __init__(
        self,
        *,
        plan: Plan,
        log: LogWriter,
        operator: Operator,
        done: set[PointKey] | None = None,
        attempts: dict[PointKey, int] | None = None,
    ) -> None:
        self.log = log
        self.operator = operator
        self.outcome = Outcome()
        self.done = set(done or ())  # decided for good: accepted or skipped (all logs)
        self.attempts = dict(attempts or {})  # per point, attempts so far (all logs)
        # What is left to do, in the plan's visiting order; a point leaves it once decided.
        self.pending = [p for p in plan.points if p.ok and p.point.key not in self.done]
        self.pending_settle_s = sum(p.point.settle_s for p in self.pending)

    def next_attempt(self, planned: PlannedPoint) -> int:
        """The number of the attempt about to start at this point (1 for a first one)."""
        key = planned.point.key
        self.attempts[key] = self.attempts.get(key, 0) + 1
        return self.attempts[key]

    def summary(self) -> str:
        o = self.outcome
        return f"{o.accepted} accepted, {o.skipped} skipped, {o.repeated} repeated"

    def decide(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult | None,
        tally: Tally | None = None,
    ) -> None:
        """The decision on disk (durably), then counted."""
        # Whole or not at all: a decision logged but not counted would be logged again.
        with shielded():
            self._record(planned, attempt, answer, result, tally)

    def _record(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult | None,
        tally: Tally | None,
    ) -> None:
        p = planned.point
        # A skipped point has no measurement to analyse and no verdict: null, never 0 or true
        # (its samples stay on /cts/samples).
        verdict = None if answer.decision is Decision.SKIPPED else result
        error = None if verdict is None or verdict.error is None else verdict.error.as_json()
        moved = tally or Tally()
        self.log.write_durable(
            POINT,
            {
                "run": p.run,
                "index": p.index,
                "repeat": p.repeat,
                "point": p.point,
                "attempt": attempt,
                "decision": answer.decision.value,
                "mach": p.mach,
                "pressure_bar": p.pressure_bar,
                "theta_deg": p.theta_deg,
                "commanded": _finite(commanded_of(planned).as_json()),
                "measured": _measured(verdict),
                "error": error,
                "in_tolerance": None if verdict is None else verdict.in_tolerance,
                "note": answer.note,
                "operator": self.operator.name,
                "mode": "interactive" if self.operator.interactive else "auto",
                "reason": answer.reason or planned.reason,
                "move_s": moved.move_s,
                "wall_s": moved.wall_s if result is None else result.wall_s,
                "settle_s": 0.0 if result is None else result.settle_s,
            },
        )
        self._count(planned, answer)

    def _count(self, planned: PlannedPoint, answer: Answer) -> None:
        p = planned.point
        self.outcome.saved += 1
        self.outcome.last_saved = f"{p.run} point {p.index}: {answer.decision.value}"
        if answer.decision is Decision.ACCEPTED:
            self.outcome.accepted += 1
        elif answer.decision is Decision.SKIPPED:
            self.outcome.skipped += 1
        if answer.decision in (Decision.ACCEPTED, Decision.SKIPPED):
            self.done.add(p.key)
            # By its key: a captive trajectory decides its point with the pose it ended at.
            for left in [q for q in self.pending if q.point.key == p.key]:
                self.pending.remove(left)
                self.pending_settle_s -= left.point.settle_s


def _measured(result: PointResult | None) -> dict[str, float] | None:
    return None if result is None or result.measured is None else result.measured.as_json()


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: finite_or_none(v) for k, v in values.items()}

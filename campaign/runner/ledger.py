"""The record of a session's decisions: each one on disk before anything moves again.

Every answer at a point (accepted, repeated, skipped, aborted) is one /cts/point
message written durably (flushed and fsynced), counted in the session's `Outcome`,
and, once final (accepted or skipped), takes the point off what is left to do. A
decision is recorded whole or not at all: no signal cuts it in two, so a decision
logged is never logged again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from campaign.decisions import Answer, Decision
from campaign.interrupts import shielded
from campaign.log import POINT, LogFailed, LogWriter, finite_or_none
from campaign.planning import Plan, PlannedPoint
from campaign.runner.execute import Tally
from campaign.runner.measurement import (
    PointResult,
    commanded_of,
    uncertainty_json,
    verdict_json,
)
from campaign.runner.operator import Operator
from schemas.expand import PointKey


@dataclass
class Outcome:
    """How a session went: its counts, and why it ended if it did not complete."""

    accepted: int = 0
    skipped: int = 0
    repeated: int = 0  # the operator's choice (or --yes's): the attempt made again
    retried: int = 0  # attempts made again after a fault, a Ctrl-C or a refusal
    out_of_tolerance_accepted: int = 0
    undecided_accepted: int = 0  # accepted while the uncertainty could not tell in from out
    # Per kind of step that ran ("acquire", ...): its runs that failed, and the accepted
    # attempts whose step found something wrong that the operator accepted (the
    # conditions out of tolerance).
    step_failed: dict[str, int] = field(default_factory=dict)
    step_waived: dict[str, int] = field(default_factory=dict)
    aborted: bool = False
    refused: bool = False  # the route from where the movers were was unsafe: nothing moved
    reason: str = ""
    log_failed: LogFailed | None = None  # the disk refused a log write: the session stopped
    saved: int = 0  # decisions written durably by this session
    last_saved: str = ""  # the last of them ("R1 point 2: accepted")


# How the closing line names a kind of step's failed runs and the attempts accepted with
# what it found wrong; a kind not named here reads "2 failed KIND steps".
_FAILED_NOUN = {
    "acquire": "failed acquisition",
    "conditions": "failed conditions reading",
    "instrument": "failed instrument reading",
}
_WAIVED_TEXT = {"conditions": "accepted with the tunnel conditions out of tolerance"}


def counts_line(o: Outcome) -> str:
    """The session's closing line: the decisions, then what the steps found (each kind
    that ran: its failed runs, and the points accepted despite what it found)."""
    undecided = f", {o.undecided_accepted} undecided" if o.undecided_accepted else ""
    line = (
        f"{o.accepted} accepted ({o.out_of_tolerance_accepted} out of tolerance{undecided}), "
        f"{o.skipped} skipped, {o.repeated} repeated, {o.retried} retried"
    )
    for kind, failed in o.step_failed.items():
        noun = _FAILED_NOUN.get(kind, f"failed {kind} step")
        line += f", {failed} {noun}{'' if failed == 1 else 's'}"
        if kind in _WAIVED_TEXT:
            line += f", {o.step_waived.get(kind, 0)} {_WAIVED_TEXT[kind]}"
    return line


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
        counts = f"{o.accepted} accepted, {o.skipped} skipped"
        return f"{counts}, {o.repeated} repeated, {o.retried} retried"

    def reopen(self, planned: PlannedPoint) -> None:
        """A point decided for good made to do again (the operator goes to it)."""
        self.done.discard(planned.point.key)
        if planned not in self.pending:
            self.pending.append(planned)
            self.pending_settle_s += planned.point.settle_s

    def to_front(self, planned: PlannedPoint) -> None:
        """This pending point is the next one visited; the others keep their order."""
        self.pending.remove(planned)
        self.pending.insert(0, planned)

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
                "in_tolerance": verdict_json(verdict),  # the decision rule's (docs/runner.md)
                "uncertainty": uncertainty_json(verdict),
                "note": answer.note,
                "operator": self.operator.name,
                "mode": "interactive" if self.operator.interactive else "auto",
                "reason": answer.reason or planned.reason,
                "retry": answer.retry,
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
        elif answer.decision is Decision.REPEATED and answer.retry:
            self.outcome.retried += 1
        elif answer.decision is Decision.REPEATED:
            self.outcome.repeated += 1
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

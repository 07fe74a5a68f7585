"""The operator's answers at a point: what the runner asks, and what a step may end with.

Beside the rooms (like `errors.py`): the runner's operator (`campaign.runner.operator`)
answers in these words, and the steps of a point (`campaign.steps`) ask in them and end
an attempt with an `Answer` when the operator skips or aborts.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from schemas.expand import PointKey


class Decision(StrEnum):
    """What became of one attempt at one point (the `decision` of a /cts/point message)."""

    ACCEPTED = "accepted"
    REPEATED = "repeated"
    SKIPPED = "skipped"
    ABORTED = "aborted"


class Recovery(StrEnum):
    """What to do after a fault or an interrupt stopped the movers, or a step failed."""

    RETRY = "retry"
    SKIP = "skip"
    ABORT = "abort"  # the movers stay where they stopped
    ABORT_AND_PARK = "abort-and-park"  # a checked move to park first, then abort


class ConditionsChoice(StrEnum):
    """What to do when the tunnel's measured conditions are out of tolerance at a point."""

    WAIT = "wait"  # wait for the tunnel, then read the conditions again
    ACCEPT = "accept"  # take the data at these conditions
    SKIP = "skip"
    ABORT = "abort"


@dataclass(frozen=True)
class Answer:
    """A decision at one point. `note` is only what the operator typed; `reason` is the
    cause (a skip's reason, why the campaign aborted, what --yes decided)."""

    decision: Decision
    note: str = ""
    reason: str = ""
    park: bool = False  # an abort that moves to park (checked) before the session ends
    retry: bool = False  # a repeated attempt the runner makes after a problem (not a repeat)


class Aborted(Exception):
    """The campaign stops here; the reason is logged and shown. `park`: the operator
    chose to end with the movers at park (a checked move) rather than where they are."""

    def __init__(self, reason: str, park: bool = False, note: str = "") -> None:
        super().__init__(reason)
        self.park = park
        self.note = note  # what the operator typed at the point, kept in its decision


class PromptAborted(Aborted):
    """A Ctrl-C at a question, and the operator chose to abort (park or stay) rather
    than go back to the question."""


class Control(StrEnum):
    """A run-control command the operator types at the decision prompt or while settling."""

    PAUSE = "pause"  # hold the rig at the point until the operator goes on
    SKIP_AHEAD = "skip-ahead"  # the next point is skipped before it is moved to
    GO_TO = "go-to"  # the next point moved to is this one (its legs checked as any)


@dataclass(frozen=True)
class RunCommand:
    """One run-control command: what, and for `go-to` the point; for `skip-ahead` why."""

    control: Control
    target: PointKey | None = None
    reason: str = ""

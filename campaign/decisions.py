"""The operator's answers at a point: what the runner asks, and what a step may end with.

Beside the rooms (like `errors.py`): the runner's operator (`campaign.runner.operator`)
answers in these words, and the steps of a point (`campaign.steps`) ask in them and end
an attempt with an `Answer` when the operator skips or aborts.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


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

"""A point's steps in one session: each kind started once, run in order at a settled point.

The session (or a captive trajectory's loop) hands every settled, measured attempt
here: before the operator decides (`when: every-attempt`), and once the operator
accepted it (`when: accepted-only`). The point's steps run in their order
(`conditions` before `acquire`); the first that ends the attempt (skipped or
aborted by the operator, after a failure) stops the others. What each read comes
back typed (`StepsDone.results`), not only whether the attempt goes on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from campaign.decisions import Answer
from campaign.steps.kind import Settled, StepContext, StepKind, StepResult
from campaign.steps.registry import STEP_KINDS


@dataclass(frozen=True)
class StepsDone:
    """The steps of one attempt that ran, in order, and the answer that ended it, if any."""

    results: tuple[StepResult, ...] = ()
    end: Answer | None = None  # None: the attempt goes on (the operator decides)

    def values(self, kind: str) -> Mapping[str, float]:
        """What the step of this kind read ({} when it did not run)."""
        return next((r.values for r in self.results if r.kind == kind), {})


class SessionSteps:
    """The steps of a session's points."""

    def __init__(self, context: StepContext, kinds: Sequence[StepKind] = STEP_KINDS) -> None:
        self.context = context
        self.runners = {kind.schema.key: kind.start(context) for kind in kinds}

    def at_point(self, at: Settled, when: str) -> StepsDone:
        """The steps of this point that run `when` ("every-attempt", "accepted-only")."""
        results: list[StepResult] = []
        for spec in at.planned.point.steps.specs:  # in their order at a point
            if spec.when != when:
                continue
            runner = self.runners.get(spec.kind)
            if runner is None:
                raise LookupError(f"no kind of step '{spec.kind}' in this session")
            result = runner.run(spec, at)
            results.append(result)
            if result.end is not None:
                return StepsDone(tuple(results), result.end)
        return StepsDone(tuple(results))

"""Every kind of step, listed once (no kind registers itself by being imported).

A new kind is one module in this room (its `StepKind`), its run-matrix half in
`schemas/steps.py` (a `StepSchema` in `STEP_SCHEMAS`), and its line here
(docs/architecture.md, "Adding a kind of step").
"""

from __future__ import annotations

from collections.abc import Sequence

from campaign.log import Channel
from campaign.steps.acquire import Acquire
from campaign.steps.conditions import Conditions
from campaign.steps.instrument import Instrument
from campaign.steps.kind import StepKind
from schemas.steps import StepSchema

# In the order of schemas.steps.STEP_SCHEMAS (the order their keys are documented).
STEP_KINDS: tuple[StepKind, ...] = (Acquire(), Conditions(), Instrument())


def step_schemas(kinds: Sequence[StepKind] = STEP_KINDS) -> tuple[StepSchema, ...]:
    """The run-matrix halves of these kinds, for schemas.expand.load_matrix."""
    return tuple(kind.schema for kind in kinds)


def step_channels(kinds: Sequence[StepKind] = STEP_KINDS) -> tuple[Channel, ...]:
    """Every channel these kinds write, each once."""
    seen: dict[str, Channel] = {}
    for kind in kinds:
        for channel in kind.channels:
            seen.setdefault(channel.topic, channel)
    return tuple(seen.values())

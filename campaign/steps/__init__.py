"""The steps of a point once it is settled: one module per kind (docs/architecture.md).

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "COLUMN_KEY": "kind",
    "Pose": "kind",
    "Settled": "kind",
    "StepContext": "kind",
    "StepDisplay": "kind",
    "StepKind": "kind",
    "StepOperator": "kind",
    "StepResult": "kind",
    "StepRunner": "kind",
    "Transport": "kind",
    "STEP_KINDS": "registry",
    "step_channels": "registry",
    "step_schemas": "registry",
    "SessionSteps": "point",
    "StepsDone": "point",
    "Acquire": "acquire",
    "acquisitions_frame": "acquire",
    "Conditions": "conditions",
    "conditions_readings": "conditions",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.steps.acquire import Acquire, acquisitions_frame
    from campaign.steps.conditions import Conditions, conditions_readings
    from campaign.steps.kind import (
        COLUMN_KEY,
        Pose,
        Settled,
        StepContext,
        StepDisplay,
        StepKind,
        StepOperator,
        StepResult,
        StepRunner,
        Transport,
    )
    from campaign.steps.point import SessionSteps, StepsDone
    from campaign.steps.registry import STEP_KINDS, step_channels, step_schemas

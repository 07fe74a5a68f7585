"""The steps of a point once it is settled: one module per kind (docs/architecture.md).

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.steps.acquire import Acquire as Acquire
    from campaign.steps.acquire import acquisitions_frame as acquisitions_frame
    from campaign.steps.conditions import Conditions as Conditions
    from campaign.steps.conditions import conditions_readings as conditions_readings
    from campaign.steps.kind import COLUMN_KEY as COLUMN_KEY
    from campaign.steps.kind import Pose as Pose
    from campaign.steps.kind import Settled as Settled
    from campaign.steps.kind import StepContext as StepContext
    from campaign.steps.kind import StepDisplay as StepDisplay
    from campaign.steps.kind import StepKind as StepKind
    from campaign.steps.kind import StepOperator as StepOperator
    from campaign.steps.kind import StepResult as StepResult
    from campaign.steps.kind import StepRunner as StepRunner
    from campaign.steps.kind import Transport as Transport
    from campaign.steps.point import SessionSteps as SessionSteps
    from campaign.steps.point import StepsDone as StepsDone
    from campaign.steps.registry import STEP_KINDS as STEP_KINDS
    from campaign.steps.registry import step_channels as step_channels
    from campaign.steps.registry import step_schemas as step_schemas
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)

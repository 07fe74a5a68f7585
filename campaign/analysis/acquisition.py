"""The tunnel's data beside the positioning: each kind of step's columns per decision.

Each /cts/point decision is joined with what every kind of step
(campaign.steps.STEP_KINDS) gives for the same attempt in the same log:
`(session, run, index, attempt)`. The `acquire` step's last acquisition gives
`acquisition_status`, `acquisition_message`, `value_<name>` and `acquisitions`, the
`conditions` step's last reading `conditions_in_tolerance` and `conditions_<name>`
(docs/analysis.md). The acquisitions one by one are `acquisitions_frame`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd

from campaign.log import RawLog
from campaign.steps import COLUMN_KEY, STEP_KINDS, StepKind
from campaign.steps import acquisitions_frame as acquisitions_frame

KEY = COLUMN_KEY


@dataclass(frozen=True)
class FailedAcquisition:
    session: int
    run: str
    index: int
    attempt: int
    acquisition: int
    problem: str
    resumed: bool


def join_steps(
    points: pd.DataFrame,
    raws: Sequence[RawLog],
    t0_ns: int,
    kinds: Sequence[StepKind] = STEP_KINDS,
) -> tuple[pd.DataFrame, tuple[str, ...]]:
    """The points with every kind's columns of each attempt, and the names of those columns."""
    added: list[str] = []
    for kind in kinds:
        frame = kind.columns(raws, t0_ns)
        if frame is None or not len(frame):
            continue
        points = points.merge(frame, on=KEY, how="left", validate="many_to_one")
        added += [c for c in frame.columns if c not in KEY]
    return points, tuple(added)


def failed_acquisitions(acquisitions: pd.DataFrame) -> list[FailedAcquisition]:
    if not len(acquisitions):
        return []
    failed = acquisitions[~acquisitions["ok"]].to_dict("records")
    return [
        FailedAcquisition(
            int(r["session"]),
            str(r["run"]),
            int(r["index"]),
            int(r["attempt"]),
            int(r["acquisition"]),
            str(r["problem"]),
            bool(r["resumed"]),
        )
        for r in failed
    ]

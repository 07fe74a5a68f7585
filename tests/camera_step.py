"""`camera`: a kind of step made through the public interface (docs/architecture.md).

A schlieren camera triggered at every settled point: a program or a TCP service like
`acquire`'s, with one field of its own (`frames`); each trigger is a /cts/camera
record; the points table gets `camera_ok` and `camera_images` of each attempt.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from pydantic import Field

from campaign.decisions import Recovery
from campaign.log import STEP_RUN_FIELDS, Channel, RawLog, object_schema
from campaign.steps import COLUMN_KEY, Settled, StepContext, StepKind, StepResult, StepRunner
from campaign.steps.exchange import ask_failed, end, record, request, run, run_fields
from schemas.expand import StepSpec
from schemas.steps import Step, StepSchema

if TYPE_CHECKING:
    import pandas as pd


class CameraStep(Step):
    """The transport's fields (command or tcp, timeout_s, when, attach) and its own."""

    frames: int = Field(default=1, ge=1, le=100)


CAMERA_CHANNEL = Channel(
    "/cts/camera",
    "cts.Camera",
    object_schema(
        "One trigger of the schlieren camera at a point",
        {
            "run": {"type": "string"},
            "index": {"type": "integer"},
            "attempt": {"type": "integer"},
            "frames": {"type": "integer"},
            "images": {"type": "integer"},
            **STEP_RUN_FIELDS,
        },
        ["run", "index", "attempt", "frames"],
    ),
)


class Camera:
    """The `camera` kind: campaign.steps.StepKind."""

    schema = StepSchema("camera", order=30, model=CameraStep)  # after conditions and acquire
    channels = (CAMERA_CHANNEL,)

    def start(self, context: StepContext) -> StepRunner:
        return _Triggers(context)

    def columns(self, raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame | None:
        import pandas as pd

        rows = [
            {
                "session": session,
                "run": c["run"],
                "index": c["index"],
                "attempt": c["attempt"],
                "camera_ok": c["ok"],
                "camera_images": c["images"],
            }
            for session, raw in enumerate(raws)
            for c in raw.decode(CAMERA_CHANNEL.topic)
        ]
        return pd.DataFrame(rows).drop_duplicates(COLUMN_KEY, keep="last") if rows else None


class _Triggers:
    def __init__(self, context: StepContext) -> None:
        self.context = context

    def run(self, spec: StepSpec, at: Settled) -> StepResult:
        p = at.planned.point
        frames = spec.model.frames if isinstance(spec.model, CameraStep) else 1
        while True:
            outcome = run(self.context, spec, request("camera", self.context, at, frames=frames))
            record(
                self.context,
                CAMERA_CHANNEL,
                {
                    "run": p.run,
                    "index": p.index,
                    "attempt": at.attempt,
                    "frames": frames,
                    "images": len(outcome.files),
                    **run_fields(outcome, outcome.problem),
                },
            )
            values = dict(outcome.reply.values) if outcome.reply else {}
            if outcome.ok:
                return StepResult("camera", True, values, outcome=outcome)
            recovery = ask_failed(self.context, f"CAMERA FAILED: {outcome.problem}")
            if recovery is not Recovery.RETRY:
                answer = end(recovery, f"camera: {outcome.problem}", self.context)
                return StepResult("camera", False, values, answer, outcome)


KIND: StepKind = Camera()  # the type checker holds it to the Protocol

"""The `instrument` step: the external instrument's reading of the model pose at a settled point.

A laser tracker or a photogrammetry system, as a program or a TCP service of the
same form as `acquire` (docs/acquisition.md), reads where the model is, in the
instrument's own frame: its reply's values hold `x_mm`, `y_mm` and `alpha_deg`.
Each reading is a /cts/instrument record with the movers as commanded, which
`cts calibrate geometry LOG.mcap` fits against (docs/calibration.md). A reply
without the three finite values is a failed reading: run it again, skip the
point, or abort. Under `--sim-truth` the request also holds `sim_true_pose`
(SIMULATION ONLY: where the simulated model really is), for the simulated
instrument `cts instrument-sim`. In the points table: `instrument_ok`,
`instrument_x_mm`, `instrument_y_mm`, `instrument_alpha_deg` of each attempt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from campaign.daq import StepOutcome
from campaign.decisions import Recovery
from campaign.log import INSTRUMENT, Channel, RawLog
from campaign.steps import exchange
from campaign.steps.kind import COLUMN_KEY, Settled, StepContext, StepResult, StepRunner
from schemas.expand import PointKey, StepSpec
from schemas.steps import INSTRUMENT as INSTRUMENT_SCHEMA
from schemas.steps import StepSchema

if TYPE_CHECKING:
    import pandas as pd

POSE_VALUES = ("x_mm", "y_mm", "alpha_deg")


class Instrument:
    """The `instrument` kind (campaign.steps.kind.StepKind)."""

    schema: StepSchema = INSTRUMENT_SCHEMA
    channels: tuple[Channel, ...] = (INSTRUMENT,)

    def start(self, context: StepContext) -> StepRunner:
        return _Readings(context)

    def columns(self, raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame | None:
        import pandas as pd

        rows = []
        for session, raw in enumerate(raws):
            for r in raw.decode(INSTRUMENT.topic):
                pose = r.get("pose") or {}
                rows.append(
                    {
                        "session": session,
                        "run": r["run"],
                        "index": int(r["index"]),
                        "attempt": int(r["attempt"]),
                        "instrument_ok": bool(r.get("ok")),
                        **{f"instrument_{k}": pose.get(k) for k in POSE_VALUES},
                    }
                )
        if not rows:
            return None
        return pd.DataFrame(rows).drop_duplicates(COLUMN_KEY, keep="last")


def pose_problem(values: dict[str, float]) -> str:
    """Why a reply's values are not a pose ('' when they are)."""
    missing = [k for k in POSE_VALUES if k not in values]
    if missing:
        return f"malformed reply: no values.{missing[0]} (an instrument answers the pose)"
    bad = [k for k in POSE_VALUES if not math.isfinite(values[k])]
    return f"malformed reply: values.{bad[0]} is not finite" if bad else ""


class _Readings:
    def __init__(self, context: StepContext) -> None:
        self.context = context
        self.readings: dict[tuple[PointKey, int], int] = {}  # per attempt

    def run(self, spec: StepSpec, at: Settled) -> StepResult:
        p = at.planned.point
        failed = 0
        while True:
            key = (p.key, at.attempt)
            self.readings[key] = self.readings.get(key, 0) + 1
            outcome, problem, values = self._read(spec, at, self.readings[key])
            if not problem:
                return StepResult("instrument", True, values, outcome=outcome, failed=failed)
            failed += 1
            recovery = exchange.ask_failed(self.context, f"INSTRUMENT READING FAILED: {problem}")
            if recovery is not Recovery.RETRY:
                end = exchange.end(recovery, f"instrument: {problem}", self.context)
                return StepResult("instrument", False, values, end, outcome, failed=failed)

    def _read(
        self, spec: StepSpec, at: Settled, reading: int
    ) -> tuple[StepOutcome, str, dict[str, float]]:
        """One reading, logged and shown: (its run, its problem, the pose's values)."""
        p = at.planned.point
        request = exchange.request("instrument", self.context, at, reading=reading)
        truth = self.context.sim_true_pose
        if truth is not None:  # SIMULATION ONLY: for the simulated instrument
            request["sim_true_pose"] = dict(zip(POSE_VALUES, truth(p.theta_deg), strict=True))
        outcome = exchange.run(self.context, spec, request)
        values = dict(outcome.reply.values) if outcome.reply else {}
        problem = outcome.problem or pose_problem(values)
        commanded = at.commanded.as_json()
        axes = ("dx", "dyf", "dym")
        pots = None if at.measured is None else at.measured.as_json()
        measured = None if pots is None else {f"{a}_mm": pots[f"{a}_mm"] for a in axes}
        record: dict[str, Any] = {
            "run": p.run,
            "index": p.index,
            "attempt": at.attempt,
            "reading": reading,
            "theta_deg": p.theta_deg,
            "movers": {f"{a}_mm": commanded[f"{a}_mm"] for a in axes},
            "measured_movers": None
            if measured is None
            else {f"{a}_mm": measured[f"{a}_mm"] for a in axes},
            "pose": None if problem else {k: values[k] for k in POSE_VALUES},
            "instrument": exchange.daq_text(spec),
            "message": outcome.reply.message if outcome.reply else "",
            **exchange.run_fields(outcome, problem),
        }
        exchange.record(self.context, INSTRUMENT, record)
        self.context.display.message(_line(reading, outcome, problem, values))
        return outcome, problem, values


def _line(reading: int, outcome: StepOutcome, problem: str, values: dict[str, float]) -> str:
    if problem:
        return f"  Instrument reading {reading}: FAILED: {problem}{exchange.stderr_hint(outcome)}"
    return (
        f"  Instrument reading {reading}: x {values['x_mm']:.4f} mm, y {values['y_mm']:.4f} mm, "
        f"alpha {values['alpha_deg']:.5f} deg (its frame)"
    )

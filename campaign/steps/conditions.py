"""The `conditions` step: the tunnel's actual conditions read at a settled point and checked.

Its reply's values must hold the tunnel's `mach` and `pressure_bar`; they are
checked against the point's `conditions_tolerance` (docs/acquisition.md). Each
reading is a /cts/conditions record of kind `measured`; out of tolerance the
operator waits and reads again, accepts them, skips the point or aborts. The values
read are the step's result. In the points table: `conditions_in_tolerance` and
`conditions_<name>` of each attempt's last reading.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from campaign.daq import StepOutcome
from campaign.decisions import ConditionsChoice, Recovery
from campaign.interrupts import waiting
from campaign.log import CONDITIONS, Channel, RawLog
from campaign.steps import exchange
from campaign.steps.kind import COLUMN_KEY, Settled, StepContext, StepResult, StepRunner
from schemas.expand import MatrixPoint, PointKey, StepSpec
from schemas.steps import CONDITIONS as CONDITIONS_SCHEMA
from schemas.steps import CONDITIONS_TOLERANCE, StepSchema

if TYPE_CHECKING:
    import pandas as pd


class Conditions:
    """The `conditions` kind (campaign.steps.kind.StepKind)."""

    schema: StepSchema = CONDITIONS_SCHEMA
    channels: tuple[Channel, ...] = (CONDITIONS,)

    def start(self, context: StepContext) -> StepRunner:
        return _Readings(context)

    def columns(self, raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame | None:
        readings = conditions_readings(raws, t0_ns)
        return readings.drop_duplicates(COLUMN_KEY, keep="last") if len(readings) else None


class _Readings:
    def __init__(self, context: StepContext) -> None:
        self.context = context
        self.readings: dict[PointKey, int] = {}  # per point, in this session

    def run(self, spec: StepSpec, at: Settled) -> StepResult:
        p = at.planned.point
        while True:
            self.readings[p.key] = self.readings.get(p.key, 0) + 1
            outcome, problem, in_tolerance, measured = self._read(spec, at)
            if in_tolerance:
                return StepResult("conditions", True, measured, outcome=outcome)
            if in_tolerance is False:  # read, and out of tolerance
                choice = self._ask(problem)
                if choice is ConditionsChoice.WAIT:
                    continue
                if choice is ConditionsChoice.ACCEPT:
                    self.context.log.event(
                        "conditions",
                        f"{exchange.where(p)}: accepted out of tolerance: {problem}",
                        "warning",
                    )
                    return StepResult("conditions", True, measured, outcome=outcome)
                recovery = Recovery.SKIP if choice is ConditionsChoice.SKIP else Recovery.ABORT
            else:
                recovery = exchange.ask_failed(
                    self.context, f"CONDITIONS READING FAILED: {problem}"
                )
            if recovery is Recovery.RETRY:
                continue
            end = exchange.end(recovery, f"tunnel conditions: {problem}", self.context)
            return StepResult("conditions", False, measured, end, outcome)

    def _read(
        self, spec: StepSpec, at: Settled
    ) -> tuple[StepOutcome, str, bool | None, dict[str, float]]:
        """One reading, logged and shown: (its run, problem, in tolerance, values)."""
        p = at.planned.point
        reading = self.readings[p.key]
        request = exchange.request("conditions", self.context, at, reading=reading)
        outcome = exchange.run(self.context, spec, request)
        problem, in_tolerance, measured = _verdict(p, outcome)
        tolerance = p.steps.setting(CONDITIONS_TOLERANCE)
        exchange.record(
            self.context,
            CONDITIONS,
            {
                "kind": "measured",
                "run": p.run,
                "index": p.index,
                "attempt": at.attempt,
                "reading": reading,
                "mach": p.mach,
                "pressure_bar": p.pressure_bar,
                "theta_deg": p.theta_deg,
                "operator": self.context.operator.name,
                "measured_mach": measured.get("mach"),
                "measured_pressure_bar": measured.get("pressure_bar"),
                "tolerance_mach": float(tolerance.mach or 0.0),
                "tolerance_pressure_bar": float(tolerance.pressure_bar or 0.0),
                "in_tolerance": in_tolerance,
                "values": measured,
                "message": outcome.reply.message if outcome.reply else "",
                **exchange.run_fields(outcome, problem),
            },
        )
        self.context.display.message(_line(p, outcome, problem, in_tolerance, measured))
        return outcome, problem, in_tolerance, measured

    def _ask(self, problem: str) -> ConditionsChoice:
        if self.context.operator.interactive:
            self.context.log.flush()
        with waiting():
            return self.context.operator.conditions_out(problem)


def _verdict(p: MatrixPoint, outcome: StepOutcome) -> tuple[str, bool | None, dict[str, float]]:
    """(problem, in tolerance (None: not read), the values read)."""
    if not outcome.ok or outcome.reply is None:
        return outcome.problem, None, dict(outcome.reply.values) if outcome.reply else {}
    values = dict(outcome.reply.values)
    missing = [k for k in ("mach", "pressure_bar") if k not in values]
    if missing:
        return f"malformed reply: no values.{missing[0]}", None, values
    tolerance = p.steps.setting(CONDITIONS_TOLERANCE)
    off = []
    for name, key, requested, tol, unit in (
        ("Mach", "mach", p.mach, float(tolerance.mach or 0.0), ""),
        ("pressure", "pressure_bar", p.pressure_bar, float(tolerance.pressure_bar or 0.0), " bar"),
    ):
        read = values[key]
        if abs(read - requested) > tol:
            off.append(f"{name} {read:g}{unit}, requested {requested:g}{unit} (tolerance {tol:g})")
    return "; ".join(f"OUT OF TOLERANCE: {o}" for o in off), not off, values


def _line(
    p: MatrixPoint,
    outcome: StepOutcome,
    problem: str,
    in_tolerance: bool | None,
    values: dict[str, float],
) -> str:
    if in_tolerance is None:
        return f"  Tunnel conditions: reading FAILED: {problem}{exchange.stderr_hint(outcome)}"
    verdict = "in tolerance" if in_tolerance else "OUT OF TOLERANCE"
    return (
        f"  Tunnel conditions: Mach {values['mach']:.4f} (requested {p.mach:g}), "
        f"{values['pressure_bar']:.4f} bar (requested {p.pressure_bar:g}): {verdict}"
    )


def conditions_readings(raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame:
    """One row per measured conditions reading; its values as conditions_<name>."""
    import pandas as pd

    rows: list[dict[str, Any]] = []
    for session, raw in enumerate(raws):
        for c in raw.decode(CONDITIONS.topic):
            if c.get("kind") != "measured":
                continue
            row = {
                "session": session,
                "run": c["run"],
                "index": int(c["index"]),
                "attempt": int(c["attempt"]),
                "conditions_in_tolerance": c.get("in_tolerance"),
            }
            for name, value in (c.get("values") or {}).items():
                row[f"conditions_{name}"] = value
            rows.append(row)
    return pd.DataFrame(rows)

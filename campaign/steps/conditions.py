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
        failed = 0
        while True:
            self.readings[p.key] = self.readings.get(p.key, 0) + 1
            outcome, problem, in_tolerance, measured = self._read(spec, at)
            failed += in_tolerance is None
            if in_tolerance:
                return StepResult("conditions", True, measured, outcome=outcome, failed=failed)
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
                    return StepResult(
                        "conditions", True, measured, outcome=outcome, failed=failed, waived=True
                    )
                recovery = Recovery.SKIP if choice is ConditionsChoice.SKIP else Recovery.ABORT
            else:
                recovery = exchange.ask_failed(
                    self.context, f"CONDITIONS READING FAILED: {problem}"
                )
            if recovery is Recovery.RETRY:
                continue
            end = exchange.end(recovery, f"tunnel conditions: {problem}", self.context)
            return StepResult("conditions", False, measured, end, outcome, failed=failed)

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
    off = [text for text, ok in _quantities(p, values) if not ok]
    return "; ".join(f"OUT OF TOLERANCE: {o}" for o in off), not off, values


def _quantities(p: MatrixPoint, values: dict[str, float]) -> list[tuple[str, bool]]:
    """Each quantity read against its request and tolerance, named, and whether it is
    within it: `Mach 0.8012 (requested 0.8): off by +0.0012, beyond the tolerance ±0.001`."""
    tolerance = p.steps.setting(CONDITIONS_TOLERANCE)
    out = []
    for name, key, requested, tol, unit in (
        ("Mach", "mach", p.mach, float(tolerance.mach or 0.0), ""),
        ("pressure", "pressure_bar", p.pressure_bar, float(tolerance.pressure_bar or 0.0), " bar"),
    ):
        read = values[key]
        off = read - requested
        ok = abs(off) <= tol
        against = f"within ±{tol:g}{unit}" if ok else f"beyond the tolerance ±{tol:g}{unit}"
        text = f"{name} {read:.4f}{unit} (requested {requested:g}{unit}): off by {off:+.4g}{unit}"
        out.append((f"{text}, {against}", ok))
    return out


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
    quantities = "; ".join(text for text, _ in _quantities(p, values))
    return f"  Tunnel conditions {verdict}: {quantities}"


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

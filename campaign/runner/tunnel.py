"""The tunnel's side at a settled point: its conditions read and checked, its data taken.

Once a point is settled and measured, the session hands it here before the
operator decides (`when: every-attempt`), or once the operator accepted it
(`when: accepted-only`). The `conditions` step reads the tunnel's actual Mach
number and pressure and checks them against the matrix's tolerance; the
`acquire` step takes the data (docs/acquisition.md). Every run of a step is
logged durably before anything is asked: an acquisition has a `started` record
before its program starts, so a session killed during it is known on resume
and the acquisition runs again, once, marked `resumed`. A failed, timed-out,
malformed or interrupted step asks retry, skip or abort (under --yes, abort).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from typing import Any

from campaign.daq import FileRecord, StepOutcome, run_step
from campaign.interrupts import MACHINE, waiting
from campaign.log import ACQUISITION, CONDITIONS, Channel, LogWriter
from campaign.runner.display import Display
from campaign.runner.measurement import PointResult
from campaign.runner.operator import Answer, ConditionsChoice, Decision, Operator, Recovery
from schemas.expand import MatrixPoint, StepSpec

PointKey = tuple[str, int]
Runner = Callable[[StepSpec, dict[str, Any]], StepOutcome]


class TunnelSteps:
    """The conditions and acquisition steps of a session's points."""

    def __init__(
        self,
        campaign: str,
        log: LogWriter,
        operator: Operator,
        display: Display,
        acquired: dict[PointKey, tuple[int, bool]] | None = None,
        runner: Runner = run_step,
    ) -> None:
        self.campaign = campaign
        self.log = log
        self.operator = operator
        self.display = display
        # Per point: acquisitions so far (all logs), and whether the last one has no decision.
        self.acquired = dict(acquired or {})
        self.readings: dict[PointKey, int] = {}
        self.run_step = runner

    def at_point(self, result: PointResult, when: str) -> Answer | None:
        """The steps of this point that run `when`; None to go on, else the answer that
        ends the attempt (skipped or aborted by the operator, after a failure)."""
        p = result.planned.point
        for spec in (p.steps.conditions, p.steps.acquire):
            if spec is None or spec.when != when:
                continue
            answer = (
                self._conditions(spec, result)
                if spec.kind == "conditions"
                else (self._acquire(spec, result))
            )
            if answer is not None:
                return answer
        return None

    # --- the conditions -------------------------------------------------------------------

    def _conditions(self, spec: StepSpec, result: PointResult) -> Answer | None:
        p = result.planned.point
        key = (p.run, p.index)
        while True:
            self.readings[key] = self.readings.get(key, 0) + 1
            request = self._request("conditions", result, reading=self.readings[key])
            outcome = self._run(spec, request)
            verdict = _conditions_verdict(p, outcome)
            problem, in_tolerance, measured = verdict
            self._record(
                CONDITIONS,
                {
                    "kind": "measured",
                    "run": p.run,
                    "index": p.index,
                    "attempt": result.attempt,
                    "reading": self.readings[key],
                    "mach": p.mach,
                    "pressure_bar": p.pressure_bar,
                    "theta_deg": p.theta_deg,
                    "operator": self.operator.name,
                    "measured_mach": measured.get("mach"),
                    "measured_pressure_bar": measured.get("pressure_bar"),
                    "tolerance_mach": p.steps.tolerance_mach,
                    "tolerance_pressure_bar": p.steps.tolerance_pressure_bar,
                    "in_tolerance": in_tolerance,
                    "values": measured,
                    "message": outcome.reply.message if outcome.reply else "",
                    **_run_fields(outcome, problem),
                },
            )
            self.display.message(_conditions_line(p, outcome, problem, in_tolerance, measured))
            if in_tolerance:
                return None
            if in_tolerance is False:  # read, and out of tolerance
                choice = self._ask_conditions(problem)
                if choice is ConditionsChoice.WAIT:
                    continue
                if choice is ConditionsChoice.ACCEPT:
                    self.log.event(
                        "conditions",
                        f"{_where(p)}: accepted out of tolerance: {problem}",
                        "warning",
                    )
                    return None
                recovery = Recovery.SKIP if choice is ConditionsChoice.SKIP else Recovery.ABORT
            else:
                recovery = self._ask_failed(f"CONDITIONS READING FAILED: {problem}")
            if recovery is Recovery.RETRY:
                continue
            return _end(recovery, f"tunnel conditions: {problem}", self.operator)

    def _ask_conditions(self, problem: str) -> ConditionsChoice:
        if self.operator.interactive:
            self.log.flush()
        with waiting():
            return self.operator.conditions_out(problem)

    # --- the acquisition ------------------------------------------------------------------

    def _acquire(self, spec: StepSpec, result: PointResult) -> Answer | None:
        p = result.planned.point
        key = (p.run, p.index)
        retry_of: int | None = None
        while True:
            count, undecided = self.acquired.get(key, (0, False))
            number = count + 1
            resumed = undecided and retry_of is None
            if resumed:
                retry_of = count  # a killed session's acquisition, never decided upon
            self.acquired[key] = (number, False)  # the next one in this session is no repeat
            request = self._request("acquire", result, acquisition=number)
            head = {
                "run": p.run,
                "index": p.index,
                "repeat": p.repeat,
                "point": p.point,
                "attempt": result.attempt,
                "acquisition": number,
                "retry_of": retry_of,
                "resumed": resumed,
                "when": spec.when,
                "daq": _daq(spec),
            }
            # Written out before the DAQ starts: a kill during it is known on resume.
            self._record(ACQUISITION, {"phase": "started", **head, "request": request}, True)
            outcome = self._run(spec, request)
            files = [
                self._attach(p, number, f) if spec.attach else _file_json(f, "")
                for f in outcome.files
            ]
            self._record(
                ACQUISITION,
                {
                    "phase": "done",
                    **head,
                    "request": request,
                    "reply": outcome.reply.as_json() if outcome.reply else None,
                    "files": files,
                    **_run_fields(outcome, outcome.problem),
                },
            )
            self.display.message(_acquisition_line(number, outcome, resumed))
            if outcome.ok:
                return None
            if outcome.interrupted:
                self.log.event(
                    "interrupt", f"Ctrl-C at {_where(p)}: the DAQ was stopped", "warning"
                )
            recovery = self._ask_failed(f"ACQUISITION FAILED: {outcome.problem}")
            if recovery is not Recovery.RETRY:
                return _end(recovery, f"acquisition {number}: {outcome.problem}", self.operator)
            retry_of = number

    def _run(self, spec: StepSpec, request: dict[str, Any]) -> StepOutcome:
        """The step, where a Ctrl-C is taken at once (campaign.interrupts): the DAQ is
        stopped and the operator asked; a SIGTERM or a second Ctrl-C aborts."""
        with waiting():
            return self.run_step(spec, request)

    def _record(self, channel: Channel, payload: dict[str, Any], started: bool = False) -> None:
        """With a person at the console: fsynced at once (they may be asked next). Under
        --yes nobody is asked: a `started` record is written out before the DAQ starts (a
        kill -9 of cts then loses nothing), any other is fsynced with what comes next at
        once: the decision, or the started record of the acquisition."""
        self.log.write(channel, payload)
        if self.operator.interactive or started:
            self.log.flush(durable=self.operator.interactive)

    def _attach(self, p: MatrixPoint, number: int, f: FileRecord) -> dict[str, Any]:
        if f.data is None:
            return _file_json(f, "")
        name = f"daq/{p.run}/{p.index}/{number}/{os.path.basename(f.path)}"
        self.log.attach(name, f.data, "application/octet-stream")
        return _file_json(f, name)

    def _ask_failed(self, problem: str) -> Recovery:
        self.display.message(problem)
        if self.operator.interactive:
            self.log.flush()
        with waiting():
            recovery = self.operator.step_failed(problem)
        if recovery is not Recovery.ABORT:
            MACHINE.handled()  # answered: the next Ctrl-C is a first one again
        return recovery

    def _request(self, step: str, result: PointResult, **number: int) -> dict[str, Any]:
        p = result.planned.point
        error = result.error
        return {
            "step": step,
            "campaign": self.campaign,
            "run": p.run,
            "index": p.index,
            "repeat": p.repeat,
            "point": p.point,
            "attempt": result.attempt,
            **number,
            "mach": p.mach,
            "pressure_bar": p.pressure_bar,
            "theta_deg": p.theta_deg,
            "commanded": _finite(result.commanded.as_json()),
            "measured": None if result.measured is None else _finite(result.measured.as_json()),
            "error": None if error is None else _finite(error.as_json()),
            "in_tolerance": result.in_tolerance,
            "settle_s": result.settle_s,
        }


def _end(recovery: Recovery, problem: str, operator: Operator) -> Answer:
    if recovery is Recovery.SKIP:
        return Answer(Decision.SKIPPED, reason=problem)
    by = " (--yes aborts: nothing is retried without a person)" if not operator.interactive else ""
    return Answer(Decision.ABORTED, reason=f"{problem}{by}")


def _conditions_verdict(
    p: MatrixPoint, outcome: StepOutcome
) -> tuple[str, bool | None, dict[str, float]]:
    """(problem, in tolerance (None: not read), the values read)."""
    if not outcome.ok or outcome.reply is None:
        return outcome.problem, None, dict(outcome.reply.values) if outcome.reply else {}
    values = dict(outcome.reply.values)
    missing = [k for k in ("mach", "pressure_bar") if k not in values]
    if missing:
        return f"malformed reply: no values.{missing[0]}", None, values
    off = []
    for name, requested, tol, unit in (
        ("Mach", p.mach, p.steps.tolerance_mach, ""),
        ("pressure", p.pressure_bar, p.steps.tolerance_pressure_bar, " bar"),
    ):
        read = values["mach" if name == "Mach" else "pressure_bar"]
        if abs(read - requested) > tol:
            off.append(f"{name} {read:g}{unit}, requested {requested:g}{unit} (tolerance {tol:g})")
    return "; ".join(f"OUT OF TOLERANCE: {o}" for o in off), not off, values


def _run_fields(outcome: StepOutcome, problem: str) -> dict[str, Any]:
    return {
        "ok": not problem,
        "problem": problem,
        "exit_code": outcome.exit_code,
        "connection_error": outcome.connection_error,
        "duration_s": outcome.duration_s,
        "stderr_tail": outcome.stderr_tail,
        "output_bytes": outcome.output_bytes,
        "output_head": outcome.output_head,
        "timed_out": outcome.timed_out,
        "interrupted": outcome.interrupted,
    }


def _file_json(f: FileRecord, attachment: str) -> dict[str, Any]:
    return {**f.as_json(), "attachment": attachment}


def _daq(spec: StepSpec) -> str:
    return spec.tcp or " ".join(json.dumps(a) if " " in a else a for a in spec.command)


def _where(p: MatrixPoint) -> str:
    return f"{p.run} point {p.index}"


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: v if math.isfinite(v) else None for k, v in values.items()}


def _values_text(values: dict[str, float], limit: int = 8) -> str:
    shown = [f"{k} {v:.6g}" for k, v in list(values.items())[:limit]]
    more = f", ... ({len(values) - limit} more)" if len(values) > limit else ""
    return ", ".join(shown) + more


def _stderr_hint(outcome: StepOutcome) -> str:
    """The last line the program wrote on stderr: usually why it failed."""
    lines = [line for line in outcome.stderr_tail.splitlines() if line.strip()]
    return f" (stderr: {lines[-1][:200]})" if lines else ""


def _acquisition_line(number: int, outcome: StepOutcome, resumed: bool) -> str:
    again = " (again: the session before stopped during it)" if resumed else ""
    took = f"{outcome.duration_s:.2f} s"
    if not outcome.ok:
        return (
            f"  DAQ acquisition {number}{again}: FAILED after {took}: {outcome.problem}"
            f"{_stderr_hint(outcome)}"
        )
    reply = outcome.reply
    assert reply is not None
    message = f": {reply.message}" if reply.message else ""
    files = f"; {len(outcome.files)} file(s)" if outcome.files else ""
    return (
        f"  DAQ acquisition {number}{again}: {reply.status} in {took}{message}\n"
        f"    {_values_text(reply.values) or 'no values'}{files}"
    )


def _conditions_line(
    p: MatrixPoint,
    outcome: StepOutcome,
    problem: str,
    in_tolerance: bool | None,
    values: dict[str, float],
) -> str:
    if in_tolerance is None:
        return f"  Tunnel conditions: reading FAILED: {problem}{_stderr_hint(outcome)}"
    verdict = "in tolerance" if in_tolerance else "OUT OF TOLERANCE"
    return (
        f"  Tunnel conditions: Mach {values['mach']:.4f} (requested {p.mach:g}), "
        f"{values['pressure_bar']:.4f} bar (requested {p.pressure_bar:g}): {verdict}"
    )

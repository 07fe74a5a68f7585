"""One exchange with the tunnel's side, as every kind of step of the transport form has it.

The request a program or service gets (docs/acquisition.md), its run (where a
Ctrl-C is taken at once), how it ran in the log's record, the durability of that
record, and the question after a failure: run it again, skip the point, or abort.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from campaign.daq import FileRecord, StepOutcome
from campaign.decisions import Answer, Decision, Recovery
from campaign.interrupts import MACHINE, waiting
from campaign.log import Channel
from campaign.steps.kind import Settled, StepContext
from schemas.expand import MatrixPoint, StepSpec


def request(kind: str, context: StepContext, at: Settled, **number: int) -> dict[str, Any]:
    """The JSON object a step's program or service gets: the point, the attempt, its
    numbering (`acquisition`, `reading`), commanded, measured and error."""
    p = at.planned.point
    error = at.error
    return {
        "step": kind,
        "campaign": context.campaign,
        "run": p.run,
        "index": p.index,
        "repeat": p.repeat,
        "point": p.point,
        "attempt": at.attempt,
        **number,
        "mach": p.mach,
        "pressure_bar": p.pressure_bar,
        "theta_deg": p.theta_deg,
        "commanded": finite(at.commanded.as_json()),
        "measured": None if at.measured is None else finite(at.measured.as_json()),
        "error": None if error is None else finite(error.as_json()),
        "in_tolerance": at.in_tolerance,
        "settle_s": at.settle_s,
    }


def run(context: StepContext, spec: StepSpec, payload: dict[str, Any]) -> StepOutcome:
    """The step, where a Ctrl-C is taken at once (campaign.interrupts): the DAQ is
    stopped and the operator asked; a SIGTERM or a second Ctrl-C aborts. While it runs
    the display shows the step, its program or service, and its time against the timeout.

    A first Ctrl-C is an interrupted step wherever it lands: inside the transport (which
    reports it so itself: campaign.daq.run_step), or as the wait ends, the answer in hand."""
    outcome: StepOutcome | None = None
    try:
        with context.display.running(f"{spec.kind} ({daq_text(spec)})", spec.timeout_s):
            with waiting():
                outcome = context.transport(spec, payload)
    except KeyboardInterrupt:
        return interrupted(outcome)
    return outcome


def interrupted(outcome: StepOutcome | None) -> StepOutcome:
    """A step stopped by a first Ctrl-C, with what it had got (or nothing)."""
    problem = "interrupted by Ctrl-C: the step was stopped"
    if outcome is None:
        return StepOutcome(False, problem, None, interrupted=True)
    return dataclasses.replace(outcome, ok=False, problem=problem, interrupted=True)


def record(
    context: StepContext, channel: Channel, payload: dict[str, Any], started: bool = False
) -> None:
    """With a person at the console: fsynced at once (they may be asked next). Under
    --yes nobody is asked: a `started` record is written out before the DAQ starts (a
    kill -9 of cts then loses nothing), any other is fsynced with what comes next at
    once: the decision, or the started record of the acquisition."""
    context.log.write(channel, payload)
    if context.operator.interactive or started:
        context.log.flush(durable=context.operator.interactive)


def run_fields(outcome: StepOutcome, problem: str) -> dict[str, Any]:
    """How the step ran, as its log record holds it (campaign.log.STEP_RUN_FIELDS)."""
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


def ask_failed(context: StepContext, problem: str) -> Recovery:
    """The problem shown, then the question: run it again, skip the point, or abort."""
    context.display.message(problem)
    if context.operator.interactive:
        context.log.flush()
    with waiting():
        recovery = context.operator.step_failed(problem)
    if recovery is not Recovery.ABORT:
        MACHINE.handled()  # answered: the next Ctrl-C is a first one again
    return recovery


def ask_held(context: StepContext, problem: str) -> Recovery:
    """A limit with `stop` exceeded: the campaign is stopped at once with the rig held
    (nothing moves, no step runs again); logged, shown, then the operator skips the point
    or aborts (under --yes: aborts, the rig held)."""
    context.log.event("limit", f"{problem}: the campaign is stopped, the rig held", "error")
    context.display.message(f"STOPPED: {problem}. The rig holds where it is.")
    with waiting():
        recovery = context.operator.held(problem)
    if recovery is not Recovery.ABORT:
        MACHINE.handled()  # answered: the next Ctrl-C is a first one again
    return recovery


def end(recovery: Recovery, problem: str, context: StepContext) -> Answer:
    """The answer that ends the attempt after the operator skipped or aborted: what
    happened and who decided (the session adds where the rig was left)."""
    operator = context.operator
    if recovery is Recovery.SKIP:
        return Answer(Decision.SKIPPED, reason=f"{problem}; skipped by {operator.name}")
    by = operator.name if operator.interactive else "--yes (nothing is retried without a person)"
    park = recovery is Recovery.ABORT_AND_PARK
    return Answer(Decision.ABORTED, reason=f"{problem}; aborted by {by}", park=park)


def file_json(f: FileRecord, attachment: str) -> dict[str, Any]:
    return {**f.as_json(), "attachment": attachment}


def daq_text(spec: StepSpec) -> str:
    """The command line or HOST:PORT, as the log names the step's other side."""
    return spec.tcp or " ".join(json.dumps(a) if " " in a else a for a in spec.command)


def where(p: MatrixPoint) -> str:
    return f"{p.run} point {p.index}"


def finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: v if math.isfinite(v) else None for k, v in values.items()}


def values_text(values: dict[str, float], limit: int = 8) -> str:
    shown = [f"{k} {v:.6g}" for k, v in list(values.items())[:limit]]
    more = f", ... ({len(values) - limit} more)" if len(values) > limit else ""
    return ", ".join(shown) + more


def stderr_hint(outcome: StepOutcome) -> str:
    """The last line the program wrote on stderr: usually why it failed."""
    lines = [line for line in outcome.stderr_tail.splitlines() if line.strip()]
    return f" (stderr: {lines[-1][:200]})" if lines else ""

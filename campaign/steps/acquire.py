"""The `acquire` step: the tunnel's data acquisition at a settled point (docs/acquisition.md).

Every acquisition is numbered per point across every session of the campaign, and
has a durable `started` record on /cts/acquisition before its program starts, so
that a session killed during it is known on resume: the acquisition then runs again,
once, marked `resumed` with `retry_of` the one left undecided. Its `done` record
holds the request, the reply and how the DAQ ran; the reply's named values are the
step's result. Limits on the reply's values (the step's `limits`) are checked before its done
record: a value outside them fails the acquisition (`stop: true`: the campaign is
held at once). In the points table: `acquisition_status`, `acquisition_message`,
`acquisition_out_of_limits`, `value_<name>` and `acquisitions` of each attempt.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from campaign.daq import FileRecord, StepOutcome
from campaign.decisions import Recovery
from campaign.log import ACQUISITION, Channel, RawLog
from campaign.steps import exchange
from campaign.steps.kind import COLUMN_KEY, Settled, StepContext, StepResult, StepRunner
from schemas.expand import MatrixPoint, PointKey, StepSpec
from schemas.steps import ACQUIRE, AcquireStep, StepSchema, ValueLimit

if TYPE_CHECKING:
    import pandas as pd


class Acquire:
    """The `acquire` kind (campaign.steps.kind.StepKind)."""

    schema: StepSchema = ACQUIRE
    channels: tuple[Channel, ...] = (ACQUISITION,)

    def start(self, context: StepContext) -> StepRunner:
        return _Acquisitions(context)

    def columns(self, raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame | None:
        acquisitions = acquisitions_frame(raws, t0_ns)
        if not len(acquisitions):
            return None
        last = acquisitions.drop_duplicates(COLUMN_KEY, keep="last")
        counts = acquisitions.groupby(COLUMN_KEY).size().rename("acquisitions").reset_index()
        values = [c for c in last.columns if c.startswith("value_")]
        status = last["status"].where(last["ok"], "failed")
        joined = last.assign(
            acquisition_status=status,
            acquisition_message=last["message"],
            acquisition_out_of_limits=last["out_of_limits"],
        )
        columns = [
            *COLUMN_KEY,
            "acquisition_status",
            "acquisition_message",
            "acquisition_out_of_limits",
            *values,
        ]
        return joined[columns].merge(counts, on=COLUMN_KEY, how="left", validate="one_to_one")


class _Acquisitions:
    def __init__(self, context: StepContext) -> None:
        self.context = context
        # Per point: acquisitions so far (all logs), and whether the last one has no decision.
        self.acquired: dict[PointKey, tuple[int, bool]] = dict(context.acquired)

    def run(self, spec: StepSpec, at: Settled) -> StepResult:
        p = at.planned.point
        retry_of: int | None = None
        failed = 0
        while True:
            count, undecided = self.acquired.get(p.key, (0, False))
            number = count + 1
            resumed = undecided and retry_of is None
            if resumed:
                retry_of = count  # a killed session's acquisition, never decided upon
            self.acquired[p.key] = (number, False)  # the next one in this session is no repeat
            outcome, checks = self._once(spec, at, number, retry_of, resumed)
            values = dict(outcome.reply.values) if outcome.reply else {}
            problem = _problem(outcome, checks)
            if not problem:
                return StepResult("acquire", True, values, outcome=outcome, failed=failed)
            failed += 1
            if outcome.interrupted:
                self.context.log.event(
                    "interrupt", f"Ctrl-C at {exchange.where(p)}: the DAQ was stopped", "warning"
                )
            where = f"acquisition {number} at {exchange.where(p)}"
            if any(c.stop and c.problem for c in checks):
                recovery = exchange.ask_held(self.context, f"LIMIT EXCEEDED: {where}: {problem}")
            else:
                recovery = exchange.ask_failed(self.context, f"ACQUISITION FAILED: {problem}")
            if recovery is not Recovery.RETRY:
                end = exchange.end(recovery, f"{where}: {problem}", self.context)
                return StepResult("acquire", False, values, end, outcome, failed=failed)
            retry_of = number

    def _once(
        self, spec: StepSpec, at: Settled, number: int, retry_of: int | None, resumed: bool
    ) -> tuple[StepOutcome, list[LimitCheck]]:
        """One acquisition: its started record, the DAQ, its limits checked, its done
        record, its line."""
        p = at.planned.point
        request = exchange.request("acquire", self.context, at, acquisition=number)
        head = {
            "run": p.run,
            "index": p.index,
            "repeat": p.repeat,
            "point": p.point,
            "attempt": at.attempt,
            "acquisition": number,
            "retry_of": retry_of,
            "resumed": resumed,
            "when": spec.when,
            "daq": exchange.daq_text(spec),
        }
        # Written out before the DAQ starts: a kill during it is known on resume.
        exchange.record(
            self.context, ACQUISITION, {"phase": "started", **head, "request": request}, True
        )
        outcome = exchange.run(self.context, spec, request)
        checks = check_limits(spec, outcome)
        problem = _problem(outcome, checks)
        files = [
            self._attach(p, number, f) if spec.attach else exchange.file_json(f, "")
            for f in outcome.files
        ]
        exchange.record(
            self.context,
            ACQUISITION,
            {
                "phase": "done",
                **head,
                "request": request,
                "reply": outcome.reply.as_json() if outcome.reply else None,
                "files": files,
                "limits": [c.as_json() for c in checks],
                **exchange.run_fields(outcome, problem),
            },
        )
        self.context.display.message(_line(number, outcome, resumed, checks))
        return outcome, checks

    def _attach(self, p: MatrixPoint, number: int, f: FileRecord) -> dict[str, Any]:
        if f.data is None:
            return exchange.file_json(f, "")
        name = f"daq/{p.run}/{p.index}/{number}/{os.path.basename(f.path)}"
        self.context.log.attach(name, f.data, "application/octet-stream")
        return exchange.file_json(f, name)


@dataclass(frozen=True)
class LimitCheck:
    """One limit of the matrix against the value the DAQ returned."""

    name: str
    value: float | None  # None: not in the reply
    limit: ValueLimit
    problem: str  # '' within the range

    @property
    def stop(self) -> bool:
        return self.limit.stop

    def as_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": self.value,
            "min": self.limit.min,
            "max": self.limit.max,
            "stop": self.limit.stop,
            "ok": not self.problem,
        }


def check_limits(spec: StepSpec, outcome: StepOutcome) -> list[LimitCheck]:
    """Every limit the step sets, against a reply that came (none checked without one)."""
    limits = spec.model.limits if isinstance(spec.model, AcquireStep) else None
    if not limits or not outcome.ok or outcome.reply is None:
        return []
    values = outcome.reply.values
    return [
        LimitCheck(name, values.get(name), limit, limit.problem(name, values.get(name)))
        for name, limit in limits.items()
    ]


def _problem(outcome: StepOutcome, checks: list[LimitCheck]) -> str:
    """Why the acquisition failed ('' when it did not): its run, else its limits."""
    if outcome.problem:
        return outcome.problem
    out = [f"{c.problem}{' (stop)' if c.stop else ''}" for c in checks if c.problem]
    return f"outside its limits: {'; '.join(out)}" if out else ""


def _line(number: int, outcome: StepOutcome, resumed: bool, checks: list[LimitCheck]) -> str:
    again = " (again: the session before stopped during it)" if resumed else ""
    took = f"{outcome.duration_s:.2f} s"
    if not outcome.ok:
        return (
            f"  DAQ acquisition {number}{again}: FAILED after {took}: {outcome.problem}"
            f"{exchange.stderr_hint(outcome)}"
        )
    reply = outcome.reply
    assert reply is not None
    message = f": {reply.message}" if reply.message else ""
    files = f"; {len(outcome.files)} file(s)" if outcome.files else ""
    problem = _problem(outcome, checks)
    limits = (
        f"\n    OUT OF LIMITS: {problem.removeprefix('outside its limits: ')}" if problem else ""
    )
    return (
        f"  DAQ acquisition {number}{again}: {reply.status} in {took}{message}\n"
        f"    {exchange.values_text(reply.values) or 'no values'}{files}{limits}"
    )


def limits_text(limits: Sequence[dict[str, Any]]) -> str:
    """The values a record found outside their limits: `normal_force_N 100 > max 80`."""
    out = []
    for c in limits:
        if c.get("ok", True):
            continue
        value = c.get("value")
        if value is None:
            out.append(f"{c['name']} missing")
        elif c.get("max") is not None and value > c["max"]:
            out.append(f"{c['name']} {value:g} > max {c['max']:g}")
        else:
            out.append(f"{c['name']} {value:g} < min {c['min']:g}")
    return "; ".join(out)


def acquisitions_frame(raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame:
    """One row per finished acquisition, campaign order; its values as value_<name>."""
    import pandas as pd

    rows: list[dict[str, Any]] = []
    for session, raw in enumerate(raws):
        times = [t for t, _ in raw.messages.get(ACQUISITION.topic, [])]
        for t, a in zip(times, raw.decode(ACQUISITION.topic), strict=True):
            if a.get("phase") != "done":
                continue
            reply = a.get("reply") or {}
            row = {
                "session": session,
                "log_time_ns": t,
                "t_s": (t - t0_ns) * 1e-9,
                "run": a["run"],
                "index": int(a["index"]),
                "attempt": int(a["attempt"]),
                "acquisition": int(a["acquisition"]),
                "retry_of": a.get("retry_of"),
                "resumed": bool(a.get("resumed", False)),
                "ok": bool(a.get("ok")),
                "problem": a.get("problem", ""),
                "status": reply.get("status", ""),
                "message": reply.get("message", ""),
                "duration_s": a.get("duration_s"),
                "exit_code": a.get("exit_code"),
                "files": len(a.get("files") or ()),
                "out_of_limits": limits_text(a.get("limits") or ()),
            }
            for name, value in (reply.get("values") or {}).items():
                row[f"value_{name}"] = value
            rows.append(row)
    return pd.DataFrame(rows)

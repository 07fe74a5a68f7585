"""The tunnel's data beside the positioning: acquisitions and measured conditions per decision.

Each /cts/point decision is joined with the last acquisition (`/cts/acquisition`,
phase `done`) and the last conditions reading (`/cts/conditions`, kind
`measured`) of the same attempt in the same log: `(session, run, index,
attempt)`. The values of the acquisition become `value_<name>` columns, those
of the conditions reading `conditions_<name>` (docs/analysis.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from campaign.log import ACQUISITION, CONDITIONS, RawLog

KEY = ["session", "run", "index", "attempt"]


@dataclass(frozen=True)
class FailedAcquisition:
    session: int
    run: str
    index: int
    attempt: int
    acquisition: int
    problem: str
    resumed: bool


def acquisitions_frame(raws: list[RawLog], t0_ns: int) -> pd.DataFrame:
    """One row per finished acquisition, campaign order; its values as value_<name>."""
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
            }
            for name, value in (reply.get("values") or {}).items():
                row[f"value_{name}"] = value
            rows.append(row)
    return pd.DataFrame(rows)


def conditions_readings(raws: list[RawLog], t0_ns: int) -> pd.DataFrame:
    """One row per measured conditions reading; its values as conditions_<name>."""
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


def join_tunnel(
    points: pd.DataFrame, acquisitions: pd.DataFrame, conditions: pd.DataFrame
) -> pd.DataFrame:
    """The points with the last acquisition and conditions reading of each attempt."""
    if len(acquisitions):
        last = acquisitions.drop_duplicates(KEY, keep="last")
        counts = acquisitions.groupby(KEY).size().rename("acquisitions").reset_index()
        values = [c for c in last.columns if c.startswith("value_")]
        status = last["status"].where(last["ok"], "failed")
        joined = last.assign(acquisition_status=status, acquisition_message=last["message"])
        columns = [*KEY, "acquisition_status", "acquisition_message", *values]
        points = points.merge(joined[columns], on=KEY, how="left", validate="many_to_one")
        points = points.merge(counts, on=KEY, how="left", validate="many_to_one")
    if len(conditions):
        last = conditions.drop_duplicates(KEY, keep="last")
        points = points.merge(last, on=KEY, how="left", validate="many_to_one")
    return points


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

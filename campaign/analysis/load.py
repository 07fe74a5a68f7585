"""One call from campaign logs to pandas DataFrames: `load(paths) -> CampaignData`.

A campaign resumed after a crash or an abort spans several logs, each naming
the one it continues (metadata `cts.resumes`). The logs given are put in
campaign order (by their first message's time), every earlier log that one of
them names but that was not given is reported, and logs of different
campaigns are refused. Logs cut off by a crash are read up to their last
complete record (campaign.log.reader).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from campaign.analysis.acquisition import acquisitions_frame, join_steps
from campaign.analysis.context import Context, rebuild
from campaign.analysis.frames import to_frame
from campaign.analysis.trajectory import Flown, flown_trajectories
from campaign.analysis.truth import join_truth, true_points, uncorrected_axes
from campaign.log import (
    ACQUISITION,
    COMMAND,
    CONDITIONS,
    EVENT,
    POINT,
    SAMPLE,
    SIM_TRUE_POSE,
    TRAJECTORY,
    Channel,
    LogFormatError,
    RawLog,
    read_log,
)
from campaign.planning import Plan
from campaign.steps import STEP_KINDS, StepKind, step_schemas
from cts_core.rig import Rig


class AnalysisError(Exception):
    """The logs cannot be analysed together (unreadable, not cts logs, different campaigns)."""


@dataclass(frozen=True)
class LogInfo:
    """One log of the campaign, as read."""

    path: Path
    session: int  # 0 for the earliest log given, in campaign order
    complete: bool
    recovery_note: str  # RawLog.recovery_note: finished cleanly, or what was recovered
    ending: str  # RawLog.ending: how the session said it ended (completed, aborted: why)
    resumes: str  # the earlier log it names, relative to its folder ("" for a first session)
    decisions: int
    samples: int
    start_time: str
    damaged: tuple[str, ...] = ()  # attachments that failed their CRC or recorded hash
    lost: tuple[str, ...] = ()  # the parts of the log that could not be read, and what they held


@dataclass
class CampaignData:
    """Everything in a campaign's logs, as DataFrames (one row per message, log order).

    points: one row per /cts/point decision, commanded_*, measured_*, error_* side
        by side (error = measured - commanded, as logged), plus session, t_s and,
        when the plan could be rebuilt, tolerance_position_mm, tolerance_alpha_deg,
        planned_move_s and planned_settle_s.
    samples: the potentiometer time series (/cts/samples), counts and mm.
    events, conditions, commands: /cts/event, /cts/conditions, /cts/command.
    Every frame has log_time_ns (host wall clock), t_s (seconds since the first
    message of the earliest log) and session (index into `logs`).
    """

    campaign: str
    logs: list[LogInfo]
    missing: list[str]  # earlier logs named by `resumes` but not given
    metadata: dict[str, str]  # the newest log's `cts` metadata
    points: pd.DataFrame
    samples: pd.DataFrame
    events: pd.DataFrame
    conditions: pd.DataFrame
    commands: pd.DataFrame
    context: Context = field(repr=False, default_factory=lambda: Context(None, None, "not built"))
    # One row per finished acquisition of the tunnel's DAQ (campaign.analysis.acquisition).
    acquisitions: pd.DataFrame = field(default_factory=pd.DataFrame)
    # The captive trajectories flown (campaign.analysis.trajectory), in the order first flown.
    trajectories: list[Flown] = field(default_factory=list)
    # The columns of `points` that the kinds of step added (campaign.steps), in order.
    step_columns: tuple[str, ...] = ()

    @property
    def rig(self) -> Rig | None:
        return self.context.rig

    @property
    def plan(self) -> Plan | None:
        return self.context.plan


# The channels and attachments an analysis reads, beside each kind of step's own channels
# (the rest of a log is not held in memory).
_TOPICS = tuple(
    c.topic
    for c in (POINT, SAMPLE, EVENT, CONDITIONS, COMMAND, ACQUISITION, SIM_TRUE_POSE, TRAJECTORY)
)
_INPUTS = ("matrix/", "rig/", "csv/")


def _read(path: Path, steps: Sequence[StepKind] = STEP_KINDS) -> RawLog:
    topics = (*_TOPICS, *(channel.topic for kind in steps for channel in kind.channels))
    try:
        raw = read_log(path, topics, lambda name: name.startswith(_INPUTS))
    except FileNotFoundError:
        raise AnalysisError(f"{path}: no such log") from None
    except (OSError, LogFormatError) as exc:
        raise AnalysisError(f"{path}: cannot read log: {exc}") from None
    if "cts" not in raw.metadata:
        raise AnalysisError(f"{path}: not a cts campaign log (no 'cts' metadata)")
    return raw


def _first_time_ns(raw: RawLog) -> int:
    firsts = [msgs[0][0] for msgs in raw.messages.values() if msgs]
    return min(firsts) if firsts else 0


def order_logs(raws: list[RawLog]) -> tuple[list[RawLog], list[str]]:
    """Campaign order, and the earlier logs named by `resumes` that are not among them."""
    campaigns = {raw.metadata["cts"].get("campaign", "") for raw in raws}
    if len(campaigns) > 1:
        names = ", ".join(f"{r.path}: '{r.metadata['cts'].get('campaign', '')}'" for r in raws)
        raise AnalysisError(f"the logs belong to different campaigns ({names})")
    ordered = sorted(raws, key=_first_time_ns)
    given = {raw.path.resolve() for raw in raws}
    missing = []
    for raw in ordered:
        earlier = raw.metadata["cts"].get("resumes", "")
        # Relative to the log's real folder (a log given through a link names its own).
        named = raw.path.resolve().parent / earlier
        if earlier and named.resolve() not in given:
            missing.append(str(named))
    return ordered, missing


def _frame(channel: Channel, raws: list[RawLog], t0_ns: int) -> pd.DataFrame:
    frames = []
    for session, raw in enumerate(raws):
        messages = raw.messages.get(channel.topic, [])
        try:
            b"".join(data for _, data in messages).decode("utf-8")  # pandas fails later on it
            frame = to_frame(channel, messages)
        except (ValueError, pa.ArrowException) as exc:  # ArrowInvalid, JSON, UTF-8
            raise AnalysisError(
                f"{raw.path}: a {channel.topic} message does not match its schema "
                f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}): "
                "the log is damaged or was not written by cts"
            ) from None
        frame.insert(1, "session", np.full(len(frame), session, dtype=np.int64))
        frames.append(frame)
    out = frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)
    out.insert(1, "t_s", (out["log_time_ns"].to_numpy() - t0_ns) * 1e-9)
    return out


def _plan_columns(points: pd.DataFrame, plan: Plan | None) -> pd.DataFrame:
    """Each decision's tolerance and planned times, looked up by (run, index)."""
    if plan is None:
        return points
    planned = pd.DataFrame(
        {
            "run": [p.point.run for p in plan.points],
            "index": [p.point.index for p in plan.points],
            "tolerance_position_mm": [p.point.tolerance_position_mm for p in plan.points],
            "tolerance_alpha_deg": [p.point.tolerance_alpha_deg for p in plan.points],
            "planned_move_s": [p.move_s for p in plan.points],
            "planned_settle_s": [p.point.settle_s for p in plan.points],
        }
    )
    return points.merge(planned, on=["run", "index"], how="left", validate="many_to_one")


def _with_position(points: pd.DataFrame) -> pd.DataFrame:
    points["error_position_mm"] = np.hypot(points["error_x_mm"], points["error_y_mm"])
    return points


def load(
    paths: Iterable[Path | str], plan: bool = True, steps: Sequence[StepKind] = STEP_KINDS
) -> CampaignData:
    """Read the logs of one campaign into DataFrames in one call.

    With plan (the default) the rig and plan are rebuilt from the newest log's
    attachments, adding tolerance and planned-time columns to `points`; each kind of
    step in `steps` adds its columns of each attempt to `points` too.
    Raises AnalysisError for unreadable logs or logs of different campaigns.
    """
    seen: dict[Path, Path] = {}
    for p in map(Path, paths):
        first = seen.setdefault(p.resolve(), p)
        if first is not p:  # its decisions would count twice
            raise AnalysisError(f"{p} is given twice (as {first} and {p})")
    raws = [_read(Path(p), steps) for p in paths]
    if not raws:
        raise AnalysisError("no log given")
    raws, missing = order_logs(raws)
    t0 = _first_time_ns(raws[0])
    context = (
        rebuild(raws[-1], step_schemas(steps))
        if plan
        else Context(None, None, "not rebuilt (plan=False)")
    )
    points = _with_position(_frame(POINT, raws, t0))
    points["uncorrected_axes"] = uncorrected_axes(raws)
    points = join_truth(points, true_points(raws))
    samples = _frame(SAMPLE, raws, t0)
    logs = [
        LogInfo(
            path=raw.path,
            session=k,
            complete=raw.complete,
            recovery_note=raw.recovery_note,
            ending=raw.ending,
            resumes=raw.metadata["cts"].get("resumes", ""),
            decisions=int((points["session"] == k).sum()),
            samples=int((samples["session"] == k).sum()),
            start_time=raw.metadata["cts"].get("start_time", ""),
            damaged=tuple(raw.damaged),
            lost=tuple(part.describe() for part in raw.lost),
        )
        for k, raw in enumerate(raws)
    ]
    try:  # each kind of step decodes its own messages: a crafted one is one line
        step_points, step_columns = join_steps(_plan_columns(points, context.plan), raws, t0, steps)
        acquisitions = acquisitions_frame(raws, t0)
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        raise AnalysisError(
            f"a message of a step (/cts/acquisition, /cts/conditions) is malformed "
            f"({type(exc).__name__}: {str(exc)[:200]}): the log is damaged or was not written "
            "by cts"
        ) from None
    return CampaignData(
        campaign=raws[-1].metadata["cts"].get("campaign", ""),
        logs=logs,
        missing=missing,
        metadata=dict(raws[-1].metadata["cts"]),
        points=step_points,
        samples=samples,
        events=_frame(EVENT, raws, t0),
        conditions=_frame(CONDITIONS, raws, t0),
        commands=_frame(COMMAND, raws, t0),
        context=context,
        trajectories=_flown(raws, context.plan),
        acquisitions=acquisitions,
        step_columns=step_columns,
    )


def _flown(raws: list[RawLog], plan: Plan | None) -> list[Flown]:
    try:
        return flown_trajectories(raws, plan)
    except (KeyError, TypeError, ValueError) as exc:
        raise AnalysisError(
            f"a /cts/trajectory message is malformed ({type(exc).__name__}: {exc}): the log is "
            "damaged or was not written by cts"
        ) from None

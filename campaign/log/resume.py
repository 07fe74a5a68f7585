"""Resuming a campaign from the logs of earlier sessions, finished or crashed.

A resumed session's log names the log it resumes (metadata `cts.resumes`, relative
to its own real folder) and that log's sha256 (`cts.resumes_sha256`), so a chain of
sessions is followed back to its first log, each link checked. A point is done
once any log holds an `accepted` or `skipped` decision for it; every other
point (never reached, `repeated` last, or `aborted`) is run again.

A log also knows the later logs that resume it: `NAME.resumed` beside it, one
line (a JSON string, the later log's absolute path) for each session that
resumed it, written before that session's log exists. Resuming a log that a
later log already resumes would do that log's points again: it is refused,
naming the newest log of the campaign (docs/runner.md).
"""

from __future__ import annotations

import difflib
import json
import math
import os
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from campaign.log.channels import ACQUISITION, OUTCOME_METADATA, POINT, TRAJECTORY
from campaign.log.lock import lock_file
from campaign.log.reader import (
    LogFormatError,
    RawLog,
    file_sha256,
    open_log,
    read_header,
    read_log,
)
from schemas.expand import PointKey
from schemas.files import read_bounded_text

FINAL_DECISIONS = ("accepted", "skipped")
MAX_CHAIN = 100
MAX_COUNT = 10**9  # an index, an attempt, an acquisition: far above any campaign's
_INPUTS = ("matrix/", "rig/", "csv/")  # the attachments a resume compares
RESUMED_SUFFIX = ".resumed"  # beside a log: the later logs that resume it, one a line
MAX_RESUMED_BYTES = 1 << 20


class ResumeError(Exception):
    """The log to resume cannot be used (missing, not a campaign log, a loop of resumes)."""


@dataclass
class Prior:
    """What earlier sessions of a campaign did."""

    logs: list[Path] = field(default_factory=list)  # newest first, each its real path
    notes: list[str] = field(default_factory=list)  # how each log ended, for the operator
    campaign: str = ""
    matrix_sha256: str = ""
    rig_sha256: str = ""
    matrix_text: str = ""
    rig_text: str = ""
    csv_texts: dict[str, str] = field(default_factory=dict)  # by path relative to the matrix
    done: set[PointKey] = field(default_factory=set)
    accepted: set[PointKey] = field(default_factory=set)  # done, less the skipped
    attempts: dict[PointKey, int] = field(default_factory=dict)
    decisions: int = 0
    # Per point: the acquisitions started in any log, and whether the last one was left
    # without a decision (the session was killed during it or before the operator answered).
    acquired: dict[PointKey, tuple[int, bool]] = field(default_factory=dict)
    sha256: str = ""  # of the newest log, as read (the new log records it: resumes_sha256)
    # The damaged parts of the chain's logs that may have held decisions or acquisitions:
    # the logs cannot prove what was decided there.
    unproven: list[str] = field(default_factory=list)
    # Per trajectory (its point): every rig pose logged, oldest first, and how it ended.
    trajectories: dict[PointKey, Flown] = field(default_factory=dict)


@dataclass
class Flown:
    """What the logs hold of a captive trajectory: its step records in order (the state is
    the coefficients they took, docs/trajectory.md) and why it ended ('' if it has not)."""

    steps: list[dict[str, Any]] = field(default_factory=list)
    ended: str = ""


def _open(path: Path, shown: Path, locks: ExitStack | None) -> RawLog:
    """The log at its real path, locked first when asked (before a byte of it is read), with
    its header checked and its sha256."""
    try:
        file = open_log(path)
    except FileNotFoundError:
        raise ResumeError(f"{shown}: no such log") from None
    except OSError as exc:
        raise ResumeError(f"{shown}: cannot read log: {exc}") from None
    with ExitStack() as stack:
        stack.enter_context(file)
        if locks is not None:
            lock_file(file, shown)  # CampaignLocked: another session has it
        try:
            raw = read_log(
                path,
                topics=(POINT.topic, ACQUISITION.topic, TRAJECTORY.topic),
                attachments=lambda name: name.startswith(_INPUTS),
                file=file,
            )
        except (OSError, LogFormatError) as exc:
            raise ResumeError(f"{shown}: cannot read log: {exc}") from None
        raw.path = shown
        _check_header(raw)
        raw.sha256 = file_sha256(file)
        if locks is not None:
            locks.push(stack.pop_all())  # the lock is held until the session ends
    return raw


def _check_header(raw: RawLog) -> None:
    if "cts" in raw.metadata:
        return
    if raw.lost:
        raise ResumeError(
            f"{raw.path}: damaged where its header was ({raw.lost[0].describe()}): not a "
            "readable cts campaign log"
        )
    if not raw.complete:
        raise ResumeError(
            f"{raw.path}: cut off before its header was written: no decision is in it; "
            "run again without --resume"
        )
    raise ResumeError(f"{raw.path}: not a cts campaign log (no 'cts' metadata)")


def read_prior(path: Path, locks: ExitStack | None = None) -> Prior:
    """Decisions of `path` and of every log it resumes, oldest first.

    Each log is found from the real path of the one that names it (a symbolic link
    given on the command line is followed first), and must be the very file the later
    log resumed (its sha256 against the later log's `resumes_sha256`). With `locks`
    every log is locked before it is read and stays locked until `locks` is closed:
    no other session can resume the campaign meanwhile (campaign.log.lock).
    """
    prior = Prior()
    chain: list[RawLog] = []
    seen: set[Path] = set()
    current: Path | None = path
    shown = path
    recorded = ""  # the sha256 the later log recorded for this one
    while current is not None:
        real = Path(os.path.realpath(current))
        if real in seen or len(chain) >= MAX_CHAIN:
            raise ResumeError(f"{shown}: the chain of resumed logs loops")
        seen.add(real)
        raw = _open(real, shown, locks)
        if recorded and raw.sha256 != recorded:
            raise ResumeError(
                f"{shown} is not the log {chain[-1].path} resumed: its sha256 differs from "
                "the resumes_sha256 recorded there (the log was replaced or changed since)"
            )
        prior.logs.append(real)
        meta = raw.metadata["cts"]
        chain.append(raw)
        earlier = meta.get("resumes", "")
        recorded = meta.get("resumes_sha256", "")
        current = (real.parent / earlier) if earlier else None
        shown = current or shown
    newest = chain[0].metadata["cts"]
    prior.sha256 = chain[0].sha256
    prior.campaign = newest.get("campaign", "")
    prior.matrix_sha256 = newest.get("matrix_sha256", "")
    prior.rig_sha256 = newest.get("rig_sha256", "")
    prior.matrix_text = _attachment_text(chain[0], "matrix")
    prior.rig_text = _attachment_text(chain[0], "rig")
    prior.csv_texts = {
        name.removeprefix("csv/"): data.decode("utf-8", errors="replace")
        for name, data in chain[0].attachments.items()
        if name.startswith("csv/")
    }
    for raw in reversed(chain):
        prior.notes.insert(0, f"{raw.path}: {_how_it_ended(raw)}")
        prior.notes[1:1] = [f"{raw.path}: DAMAGED {what}" for what in raw.damaged]
        prior.unproven += [
            f"{raw.path}: {part.describe()}"
            for part in raw.lost
            if any(part.may_hold(c.topic) for c in (POINT, ACQUISITION, TRAJECTORY))
        ]
        if raw.metadata["cts"].get("campaign", "") != prior.campaign:
            raise ResumeError(f"{raw.path}: belongs to another campaign")
        for d in _decisions(raw):
            key = (d["run"], d["index"])
            prior.decisions += 1
            prior.attempts[key] = max(prior.attempts.get(key, 0), d["attempt"])
            if d["decision"] in FINAL_DECISIONS:
                prior.done.add(key)
            if d["decision"] == "accepted":
                prior.accepted.add(key)
    prior.acquired = _acquired(chain, prior.attempts)
    prior.trajectories = _trajectories(chain)
    return prior


def _how_it_ended(raw: RawLog) -> str:
    """How the session of a log ended, as it said (its closing record), and, for a log cut
    off, how much of it was read: `ended aborted: ... (2 accepted, ...)`."""
    ended = f"ended {raw.ending}" if OUTCOME_METADATA in raw.metadata else raw.ending
    return ended if raw.complete else f"{raw.recovery_note}; {ended}"


def _count(value: Any) -> int:
    """An index, an attempt or an acquisition number as a log holds it: a whole number."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_COUNT:
        raise ValueError(f"{str(value)[:40]} is not a count from 0 to {MAX_COUNT:,}")
    return value


def _trajectories(chain: list[RawLog]) -> dict[PointKey, Flown]:
    """Each trajectory's step records across the chain, oldest first, and its end."""
    flown: dict[PointKey, Flown] = {}
    for raw in reversed(chain):
        try:
            for record in raw.decode(TRAJECTORY.topic):
                key = (_text(record["run"]), _count(record["index"]))
                entry = flown.setdefault(key, Flown())
                if record["kind"] == "end":
                    entry.ended = str(record["reason"])
                elif _count(record["evaluation"]) == len(entry.steps):
                    _replayable(record)
                    entry.steps.append(record)
                else:
                    raise ValueError(
                        f"trajectory {key[0]} point {key[1]}: rig pose {record['evaluation']} "
                        f"where {len(entry.steps)} comes next"
                    )
        except (KeyError, TypeError, ValueError) as exc:
            raise ResumeError(
                f"{raw.path}: a /cts/trajectory message is malformed ({type(exc).__name__}: "
                f"{exc}): the log is damaged or was not written by cts"
            ) from None
    return flown


_STATE_KEYS = ("t_s", "x_m", "z_m", "theta_deg", "u_m_s", "w_m_s", "q_deg_s")


def _replayable(record: dict[str, Any]) -> None:
    """What a resume replays of a pose: its state and its coefficients, numbers each
    (ValueError, KeyError or TypeError where one is not)."""
    for key in _STATE_KEYS:
        _number(record["state"][key])
    for key in ("cn", "ca", "cm"):
        _number(record["coefficients"][key])


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{str(value)[:40]} is not a finite number")
    return float(value)


def _acquired(
    chain: list[RawLog], attempts: dict[PointKey, int]
) -> dict[PointKey, tuple[int, bool]]:
    """How many acquisitions each point had, and whether the last one has no decision."""
    counts: dict[PointKey, int] = {}
    last_attempt: dict[PointKey, int] = {}
    for raw in reversed(chain):
        try:
            for a in raw.decode(ACQUISITION.topic):
                if a.get("phase") != "started":
                    continue
                key = (_text(a["run"]), _count(a["index"]))
                counts[key] = max(counts.get(key, 0), _count(a["acquisition"]))
                last_attempt[key] = _count(a["attempt"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ResumeError(
                f"{raw.path}: a /cts/acquisition message is malformed ({type(exc).__name__}: "
                f"{exc}): the log is damaged or was not written by cts"
            ) from None
    return {k: (n, last_attempt[k] > attempts.get(k, 0)) for k, n in counts.items()}


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{str(value)[:40]} is not text")
    return value


def _decisions(raw: RawLog) -> list[dict[str, Any]]:
    """The log's /cts/point decisions, each with the fields a resume needs, or ResumeError."""
    try:
        decisions = []
        for d in raw.decode(POINT.topic):
            decisions.append(
                {
                    "run": _text(d["run"]),
                    "index": _count(d["index"]),
                    "attempt": _count(d["attempt"]),
                    "decision": _text(d["decision"]),
                }
            )
    except (KeyError, TypeError, ValueError) as exc:  # JSON and UTF-8 errors are ValueErrors
        raise ResumeError(
            f"{raw.path}: a /cts/point decision is malformed ({type(exc).__name__}: {exc}): "
            "the log is damaged or was not written by cts"
        ) from None
    return decisions


# --- which later logs resume a log ---------------------------------------------------------


def resumed_marker(log: Path) -> Path:
    """The file beside a log that names every later log resuming it."""
    real = Path(os.path.realpath(log))
    return real.with_name(real.name + RESUMED_SUFFIX)


def mark_resumed(log: Path, by: Path) -> None:
    """Record beside `log` (durably, before the later log exists) that `by` resumes it.

    Raises OSError when the folder cannot be written."""
    marker = resumed_marker(log)
    line = json.dumps(os.path.abspath(by)) + "\n"
    fd = os.open(marker, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        os.write(fd, line.encode())
        os.fsync(fd)
    finally:
        os.close(fd)
    folder = os.open(marker.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)


def resumed_by(log: Path) -> list[Path]:
    """The later logs that exist and resume `log` (its marker, checked against each one's
    own header: a name whose log was never written, or resumes another, is passed over)."""
    marker = resumed_marker(log)
    try:
        text = read_bounded_text(marker, MAX_RESUMED_BYTES)
    except FileNotFoundError:
        return []
    except (OSError, UnicodeDecodeError) as exc:
        raise ResumeError(f"{marker}: cannot read: {exc}") from None
    real = Path(os.path.realpath(log))
    later = []
    for line in text.splitlines():
        try:
            name = json.loads(line)
        except ValueError:
            continue  # a line torn by a crash names nothing
        if not isinstance(name, str) or "\0" in name:
            continue
        meta = read_header(Path(name))
        earlier = (meta or {}).get("resumes", "")
        here = Path(os.path.realpath(name)).parent
        if earlier and Path(os.path.realpath(here / earlier)) == real:
            later.append(Path(name))
    return later


def newest_of(log: Path) -> Path:
    """The newest log of the campaign from `log` on, following the later logs' markers."""
    seen = {Path(os.path.realpath(log))}
    while later := resumed_by(log):
        log = later[-1]
        real = Path(os.path.realpath(log))
        if real in seen or len(seen) > MAX_CHAIN:
            break
        seen.add(real)
    return log


def _attachment_text(raw: RawLog, role: str) -> str:
    for name, data in raw.attachments.items():
        if name.startswith(f"{role}/"):
            return data.decode("utf-8", errors="replace")
    return ""


def describe_changes(
    prior: Prior,
    matrix_text: str,
    rig_text: str,
    matrix_sha: str,
    rig_sha: str,
    csv_texts: dict[str, str] | None = None,
) -> list[str]:
    """What differs between the logged inputs and today's, as lines for the operator:
    the run matrix, the rig file and every trajectory CSV the plan depends on."""
    changes = []
    compared = [
        ("run matrix", prior.matrix_sha256 != matrix_sha, prior.matrix_text, matrix_text),
        ("rig file", prior.rig_sha256 != rig_sha, prior.rig_text, rig_text),
    ]
    now = csv_texts or {}
    for name in sorted(set(prior.csv_texts) | set(now)):
        old, new = prior.csv_texts.get(name, ""), now.get(name, "")
        compared.append((f"trajectory CSV {name}", old != new, old, new))
    for what, changed, old, new in compared:
        if not changed:
            continue
        changes.append(f"the {what} changed since the logged session:")
        diff = difflib.unified_diff(
            old.splitlines(), new.splitlines(), "logged", "now", n=0, lineterm=""
        )
        lines = [line for line in diff if not line.startswith(("---", "+++", "@@"))]
        changes.extend(f"  {line}" for line in lines[:20])
        if len(lines) > 20:
            changes.append(f"  ... and {len(lines) - 20} more changed lines")
    return changes

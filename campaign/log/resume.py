"""Resuming a campaign from the logs of earlier sessions, finished or crashed.

A resumed session's log names the log it resumes (metadata `cts.resumes`),
so a chain of sessions is followed back to its first log. A point is done
once any log holds an `accepted` or `skipped` decision for it; every other
point (never reached, `repeated` last, or `aborted`) is run again.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from campaign.log.channels import ACQUISITION, POINT, TRAJECTORY
from campaign.log.reader import LogFormatError, RawLog, read_log
from schemas.expand import PointKey

FINAL_DECISIONS = ("accepted", "skipped")
MAX_CHAIN = 100


class ResumeError(Exception):
    """The log to resume cannot be used (missing, not a campaign log, a loop of resumes)."""


@dataclass
class Prior:
    """What earlier sessions of a campaign did."""

    logs: list[Path] = field(default_factory=list)  # newest first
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
    # Per trajectory (its point): every rig pose logged, oldest first, and how it ended.
    trajectories: dict[PointKey, Flown] = field(default_factory=dict)


@dataclass
class Flown:
    """What the logs hold of a captive trajectory: its step records in order (the state is
    the coefficients they took, docs/trajectory.md) and why it ended ('' if it has not)."""

    steps: list[dict[str, Any]] = field(default_factory=list)
    ended: str = ""


def _open(path: Path) -> RawLog:
    try:
        return read_log(path)
    except FileNotFoundError:
        raise ResumeError(f"{path}: no such log") from None
    except (OSError, LogFormatError) as exc:
        raise ResumeError(f"{path}: cannot read log: {exc}") from None


def read_prior(path: Path) -> Prior:
    """Decisions of `path` and of every log it resumes, oldest first."""
    prior = Prior()
    chain: list[RawLog] = []
    seen: set[Path] = set()
    current: Path | None = path
    while current is not None:
        resolved = current.resolve()
        if resolved in seen or len(chain) >= MAX_CHAIN:
            raise ResumeError(f"{current}: the chain of resumed logs loops")
        seen.add(resolved)
        raw = _open(current)
        meta = raw.metadata.get("cts")
        if meta is None and not raw.complete:
            raise ResumeError(
                f"{current}: cut off before its header was written: no decision is in it; "
                "run again without --resume"
            )
        if meta is None:
            raise ResumeError(f"{current}: not a cts campaign log (no 'cts' metadata)")
        chain.append(raw)
        earlier = meta.get("resumes", "")
        current = (current.parent / earlier) if earlier else None
    newest = chain[0].metadata["cts"]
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
        prior.logs.insert(0, raw.path)
        prior.notes.insert(0, f"{raw.path}: {raw.recovery_note}")
        prior.notes[1:1] = [f"{raw.path}: DAMAGED {what}" for what in raw.damaged]
        if raw.metadata["cts"].get("campaign", "") != prior.campaign:
            raise ResumeError(f"{raw.path}: belongs to another campaign")
        for d in _decisions(raw):
            key = (d["run"], int(d["index"]))
            prior.decisions += 1
            prior.attempts[key] = max(prior.attempts.get(key, 0), int(d["attempt"]))
            if d["decision"] in FINAL_DECISIONS:
                prior.done.add(key)
            if d["decision"] == "accepted":
                prior.accepted.add(key)
    prior.acquired = _acquired(chain, prior.attempts)
    prior.trajectories = _trajectories(chain)
    return prior


def _trajectories(chain: list[RawLog]) -> dict[PointKey, Flown]:
    """Each trajectory's step records across the chain, oldest first, and its end."""
    flown: dict[PointKey, Flown] = {}
    for raw in reversed(chain):
        try:
            for record in raw.decode(TRAJECTORY.topic):
                key = (str(record["run"]), int(record["index"]))
                entry = flown.setdefault(key, Flown())
                if record["kind"] == "end":
                    entry.ended = str(record["reason"])
                elif int(record["evaluation"]) == len(entry.steps):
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
                key = (str(a["run"]), int(a["index"]))
                counts[key] = max(counts.get(key, 0), int(a["acquisition"]))
                last_attempt[key] = int(a["attempt"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ResumeError(
                f"{raw.path}: a /cts/acquisition message is malformed ({type(exc).__name__}: "
                f"{exc}): the log is damaged or was not written by cts"
            ) from None
    return {k: (n, last_attempt[k] > attempts.get(k, 0)) for k, n in counts.items()}


def _decisions(raw: RawLog) -> list[dict[str, Any]]:
    """The log's /cts/point decisions, each with the fields a resume needs, or ResumeError."""
    try:
        decisions = raw.decode(POINT.topic)
        for d in decisions:
            str(d["run"]), int(d["index"]), int(d["attempt"]), str(d["decision"])
    except (KeyError, TypeError, ValueError) as exc:  # JSON and UTF-8 errors are ValueErrors
        raise ResumeError(
            f"{raw.path}: a /cts/point decision is malformed ({type(exc).__name__}: {exc}): "
            "the log is damaged or was not written by cts"
        ) from None
    return decisions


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

"""The rig and the plan a log was run with, rebuilt from the log's own attachments.

Every log carries the run matrix (`matrix/<file>`), the rig file (`rig/<file>`)
and the trajectory CSVs (`csv/<path relative to the matrix>`) exactly as read. Written side by side
into a scratch folder they load as they did for `cts run`, and
`campaign.planning.plan.plan_matrix` (deterministic) gives back each point's tolerance
and the estimated move and settle times.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from campaign.log import RawLog
from campaign.planning import Approach, Plan, plan_matrix
from cts_core.errors import CtsCoreError
from cts_core.rig import Rig
from schemas.expand import load_matrix
from schemas.rig import load_rig_file
from schemas.source import SourceError
from schemas.steps import STEP_SCHEMAS, StepSchema


@dataclass(frozen=True)
class Context:
    """The rig and plan of a log; None with a reason when they cannot be rebuilt."""

    rig: Rig | None
    plan: Plan | None
    note: str  # "" when both were rebuilt


def _attached(raw: RawLog, role: str) -> list[tuple[str, bytes]]:
    return [
        (name.split("/", 1)[1], data)
        for name, data in raw.attachments.items()
        if name.startswith(f"{role}/")
    ]


def rebuild(raw: RawLog, steps: tuple[StepSchema, ...] = STEP_SCHEMAS) -> Context:
    """Rig and plan from the attachments of one log (the newest of a campaign), its matrix
    read with these kinds of step."""
    rigs, matrices = _attached(raw, "rig"), _attached(raw, "matrix")
    if raw.damaged:  # a flipped bit in the matrix would change every tolerance: never guess
        return Context(None, None, f"the log is damaged: {raw.damaged[0]}")
    if not rigs:
        return Context(None, None, "the log has no rig attachment")
    meta = raw.metadata.get("cts", {})
    order = meta.get("order", "as-written")
    approach = _approach(meta.get("approach", "1"))
    with tempfile.TemporaryDirectory(prefix="cts-analyze-") as tmp:
        folder = Path(tmp)
        for role in ("rig", "matrix", "csv"):
            for name, data in _attached(raw, role):
                target = folder / _inside(name, role)
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
        try:
            spec, _, _ = load_rig_file(str(folder / Path(rigs[0][0]).name))
            rig = spec.to_rig()
        except (SourceError, ValueError, CtsCoreError) as exc:
            return Context(None, None, f"the attached rig file does not load: {_first(exc)}")
        if not matrices:
            return Context(rig, None, "the log has no run-matrix attachment")
        try:
            # The tunnel's programs stayed on the tunnel's computer: only the points count.
            matrix = load_matrix(folder / Path(matrices[0][0]).name, steps, check_programs=False)
            plan = plan_matrix(
                matrix, rig, "shortest" if order == "shortest" else "as-written", approach
            )
        except (SourceError, ValueError, CtsCoreError) as exc:
            return Context(rig, None, f"the attached run matrix does not plan: {_first(exc)}")
    return Context(rig, plan, "")


def _approach(text: str) -> Approach:
    """The run's backlash compensation; positive (the default) for logs that do not say."""
    try:
        return Approach(int(text))
    except ValueError:
        return Approach()


def _inside(name: str, role: str) -> Path:
    """Where an attachment goes in the scratch folder: a CSV keeps its path relative to
    the matrix (as the matrix names it), unless that path would leave the folder."""
    path = Path(name)
    if role == "csv" and not path.is_absolute() and ".." not in path.parts:
        return path
    return Path(path.name)


def _first(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__

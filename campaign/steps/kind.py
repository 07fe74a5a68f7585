"""The step interface: what a kind of step is, what it may use at a point, what it gives back.

Modelled on OpenHTF's phases and plugs and on ophyd-async's small Protocols. A kind
of step is a `StepKind`: its run-matrix half (`schema`, a `schemas.steps.StepSchema`:
the YAML key, the model, its order at a point, its settings), the log channels it
writes, a runner started once per session (`start`, given the session's
`StepContext`: the log, the operator, the display, what earlier sessions did), and
the columns it adds to the analysis's points table (`columns`). The session runs a
point's steps in order through `campaign.steps.point.SessionSteps`; every kind is
listed once, explicitly, in `campaign.steps.registry.STEP_KINDS`.

At a settled point a kind's runner gets the step as the matrix gives it (a
`StepSpec`) and the attempt (`Settled`: commanded, measured, error), runs it (asking
the operator to run it again, skip or abort when it fails) and returns a
`StepResult`: what it read, and whether the attempt goes on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from campaign.daq import StepOutcome, run_step
from campaign.decisions import Answer, ConditionsChoice, Recovery
from campaign.log import Channel, LogWriter, RawLog
from campaign.planning import PlannedPoint
from schemas.expand import PointKey, StepSpec
from schemas.steps import StepSchema

if TYPE_CHECKING:
    import pandas as pd

# The columns every kind's frame of analysis columns is joined on: one attempt of one log.
COLUMN_KEY = ["session", "run", "index", "attempt"]

# How a program or TCP step is run once (campaign.daq.run_step; a test may stand in).
Transport = Callable[[StepSpec, dict[str, Any]], StepOutcome]


class Pose(Protocol):
    """A pose and its movers as JSON (runner.measurement.PoseMovers)."""

    def as_json(self) -> dict[str, float]: ...


class Settled(Protocol):
    """One attempt at a settled, measured point, as a step sees it
    (campaign.runner.measurement.PointResult)."""

    @property
    def planned(self) -> PlannedPoint: ...

    @property
    def attempt(self) -> int: ...

    @property
    def commanded(self) -> Pose: ...

    @property
    def measured(self) -> Pose | None: ...  # None: the measured movers have no pose

    @property
    def error(self) -> Pose | None: ...  # measured - commanded

    @property
    def in_tolerance(self) -> bool: ...

    @property
    def settle_s(self) -> float: ...


class StepOperator(Protocol):
    """What a step may ask the operator (campaign.runner.operator.Operator has it all)."""

    @property
    def name(self) -> str: ...

    @property
    def interactive(self) -> bool: ...  # a person answers: write everything out first

    def step_failed(self, problem: str) -> Recovery:
        """Run the step again (nothing moves), skip the point, or abort."""
        ...

    def conditions_out(self, problem: str) -> ConditionsChoice:
        """Wait and read again, accept, skip or abort."""
        ...

    def held(self, problem: str) -> Recovery:
        """A limit with `stop` exceeded, the rig held: skip the point, or abort."""
        ...


class StepDisplay(Protocol):
    """Where a step tells the operator what it did (campaign.runner.display.Display)."""

    def message(self, text: str) -> None: ...

    def running(self, what: str, timeout_s: float) -> AbstractContextManager[None]:
        """While the block runs, a live line: `what`, and its time against `timeout_s`."""
        ...


@dataclass(frozen=True)
class StepContext:
    """What the kinds of step of one session may use (OpenHTF's plugs)."""

    campaign: str
    log: LogWriter
    operator: StepOperator
    display: StepDisplay
    # Per point, from the logs this session resumes: the acquisitions so far and whether
    # the last one has no decision (campaign.log.Prior.acquired).
    acquired: Mapping[PointKey, tuple[int, bool]] = field(default_factory=dict)
    transport: Transport = run_step
    # SIMULATION ONLY (--sim-truth): where the model really is, theta_deg -> (x_mm, y_mm,
    # alpha_deg) in the model frame (drivers.sim.probe); None on a real rig. The `instrument`
    # step hands it to a simulated instrument.
    sim_true_pose: Callable[[float], tuple[float, float, float]] | None = None


@dataclass(frozen=True)
class StepResult:
    """What one step came to at one attempt, after every run of it the operator chose."""

    kind: str  # the step's key: "acquire", "conditions", ...
    ok: bool  # its last run answered well (and the conditions were in tolerance, or accepted)
    values: Mapping[str, float] = field(default_factory=dict)  # the named values it read
    end: Answer | None = None  # None: the attempt goes on; else it ends so (skipped, aborted)
    outcome: StepOutcome | None = None  # its last run, as campaign.daq reports it
    failed: int = 0  # its runs at this attempt that failed (the last one included)
    waived: bool = False  # the operator accepted what it found wrong (conditions out)


class StepRunner(Protocol):
    """A kind of step in one session: it keeps what the kind counts across points."""

    def run(self, spec: StepSpec, at: Settled) -> StepResult:
        """The step once at this attempt (again while the operator asks to)."""
        ...


class StepKind(Protocol):
    """One kind of step at a settled point; registered in campaign.steps.registry."""

    @property
    def schema(self) -> StepSchema: ...  # its run-matrix half (schemas.steps)

    @property
    def channels(self) -> tuple[Channel, ...]: ...  # the log channels it writes

    def start(self, context: StepContext) -> StepRunner:
        """Its runner for one session."""
        ...

    def columns(self, raws: Sequence[RawLog], t0_ns: int) -> pd.DataFrame | None:
        """What it adds to the points table: one row per COLUMN_KEY (the attempt's last
        record), its own columns after the key's; None when the logs hold none."""
        ...

"""Shared pieces of the runner tests: a small matrix, a scripted operator, a quiet display."""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from campaign.log.writer import LogWriter
from campaign.planning.inputs import Inputs, open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner.operator import Answer, ConditionsChoice, Decision, Recovery
from campaign.runner.session import Outcome, RunOptions, Session
from campaign.runner.start import RunRequest
from drivers.host import HostDriver
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams

MATRIX = """\
campaign: runner-test
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.2
    points:
      - {x_mm: 10, y_mm: -5, alpha_deg: 0.5}
      - {x_mm: 20, y_mm: -10, alpha_deg: 1}
      - {x_mm: 40, y_mm: -30, alpha_deg: 0}
  - id: R2
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 4
    settle_s: 0.2
    points:
      - {x_mm: 30, y_mm: -30, alpha_deg: 4}
      - {x_mm: 60, y_mm: -40, alpha_deg: 2}
"""
POINTS = 5
# Three points near the park position: short moves, a small log, a quick session.
NEAR = """\
campaign: near
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.05
    points:
      - {x_mm: 270, y_mm: -10, alpha_deg: 0}
      - {x_mm: 265, y_mm: -12, alpha_deg: 0.2}
      - {x_mm: 268, y_mm: -8, alpha_deg: -0.2}
"""


def write_matrix(folder: Path, text: str = MATRIX) -> Path:
    path = folder / "matrix.yaml"
    path.write_text(text)
    return path


@dataclass
class ScriptedOperator:
    """Answers from lists; runs out -> abort (like a terminal at end of input)."""

    reviews: list[str] = field(default_factory=list)  # "a", "r", "s", "b"
    recoveries: list[str] = field(default_factory=list)  # "retry", "skip", "abort"
    step_failures: list[str] = field(default_factory=list)  # "retry", "skip", "abort"
    conditions: list[str] = field(default_factory=list)  # "wait", "accept", "skip", "abort"
    holds: list[str] = field(default_factory=list)  # "skip", "abort", "abort-and-park"
    polls: list = field(default_factory=list)  # RunCommand (or None) after each settle
    name: str = "script"
    asked: list[str] = field(default_factory=list)
    interactive: bool = True

    def confirm(self, question: str) -> bool:
        self.asked.append(question)
        return True

    def set_conditions(self, instruction: str) -> bool:
        self.asked.append(instruction)
        return True

    def permit(self, action, situation: str) -> bool:
        self.asked.append(f"{action}: {situation}")
        return True

    def review(self, result):
        code = self.reviews.pop(0) if self.reviews else "a"
        if not isinstance(code, str):  # a run-control command (campaign.decisions.RunCommand)
            return code
        decision = {
            "a": Decision.ACCEPTED,
            "r": Decision.REPEATED,
            "s": Decision.SKIPPED,
            "b": Decision.ABORTED,
        }[code]
        return Answer(decision, f"scripted {code}")

    def recover(self, problem: str) -> Recovery:
        self.asked.append(problem)
        return Recovery(self.recoveries.pop(0)) if self.recoveries else Recovery.ABORT

    def step_failed(self, problem: str) -> Recovery:
        self.asked.append(problem)
        return Recovery(self.step_failures.pop(0)) if self.step_failures else Recovery.ABORT

    def conditions_out(self, problem: str) -> ConditionsChoice:
        self.asked.append(problem)
        return (
            ConditionsChoice(self.conditions.pop(0))
            if self.conditions
            else (ConditionsChoice.ABORT)
        )

    def held(self, problem: str) -> Recovery:
        self.asked.append(problem)
        return Recovery(self.holds.pop(0)) if self.holds else Recovery.ABORT

    def poll(self):
        return self.polls.pop(0) if self.polls else None

    def paused(self, situation: str):
        self.asked.append(situation)
        return None


class QuietDisplay:
    def __init__(self) -> None:
        self.messages: list[str] = []
        self.samples = 0

    def message(self, text: str) -> None:
        self.messages.append(text)

    def point_started(self, planned, attempt, done, total, left_s) -> None:
        pass

    def sample(self, motion, pot_mm, elapsed_s) -> None:
        self.samples += 1

    def point_measured(self, result) -> None:
        pass

    @contextmanager
    def running(self, what, timeout_s):
        self.messages.append(f"running {what} (timeout {timeout_s:g} s)")
        yield

    def close(self) -> None:
        pass


@dataclass
class Rig:
    """A campaign session wired to an in-process simulated rig (sim:inf)."""

    inputs: Inputs
    driver: HostDriver
    log_path: Path

    def run(
        self, operator, display=None, done=None, attempts=None, options=None, gate=None
    ) -> Outcome:
        plan = plan_matrix(self.inputs.matrix, self.inputs.rig, gate=gate)
        with LogWriter(self.log_path) as log:
            # Enough of a header for campaign.analysis.load (the plan is not rebuilt).
            campaign = self.inputs.matrix.campaign
            log.metadata("cts", {"campaign": campaign, "points": str(len(plan.points))})
            session = Session(
                inputs=self.inputs,
                plan=plan,
                driver=self.driver,
                log=log,
                operator=operator,
                display=display or QuietDisplay(),
                options=options or RunOptions(),
                done=done,
                attempts=attempts,
                gate=gate,
            )
            return session.run()


def sim_session(folder: Path, params: SimParams | None = None, text: str = MATRIX) -> Rig:
    inputs = open_inputs(write_matrix(folder, text), None)
    # Powered up at park, as `--driver sim` is.
    params = params or SimParams(initial_mm=inputs.rig.park_mm)
    driver = HostDriver(sim_link(inputs.rig, math.inf, params), inputs.rig)
    driver.connect()
    return Rig(inputs, driver, folder / "log.mcap")


def unattended(matrix: Path, log: Path, **fields) -> RunRequest:
    """What `cts run MATRIX --driver sim:inf --yes --log LOG` asks, with `fields` beside."""
    from campaign.runner.operator import AutoOperator

    return RunRequest(
        matrix=matrix,
        rig=None,
        driver="sim:inf",
        log=log,
        operator=AutoOperator(simulator=True),
        yes=True,
        **fields,
    )

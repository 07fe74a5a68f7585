"""A trajectory one derivative at a time: where to measure next, and what the loads give.

`Stepper` joins the integrator, the forces and the frames. Its `pending`
evaluation is the state (and the model pose) at which the loads are needed;
`take(coefficients)` computes the forces by origin at that state, supplies the
derivative, and says whether a step completed and whether that step reached an
end condition (time, distance, pitch). An end the rig finds (a refused leg,
the workspace or the envelope reached) is `stop(reason)`: the trajectory ends
at the last pose measured, and nothing more is asked.

The rig loop (campaign) and the offline integration (`fly`) drive the same
`Stepper`, so the rig flies exactly what the offline model flies with the same
coefficients. The whole state of a trajectory is the sequence of coefficients
it took: `replay` feeds them again and gives back the same state, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..errors import CtsCoreError
from .forces import Forces, derivative, forces
from .integrator import Integrator, Method
from .model import Coefficients, Model
from .state import ModelPose, State, model_pose, release_state

# A step's end time within this fraction of a step of the limit counts as at the limit.
_TIME_SLACK = 1e-9


@dataclass(frozen=True)
class Ends:
    """The end conditions: full-scale time (required), the centre of gravity's distance
    from its carriage position, |pitch| beyond a limit, and a margin the rig keeps beyond
    its own collision margin and inside its workspace."""

    time_s: float
    distance_m: float | None = None
    pitch_limit_deg: float | None = None
    margin_mm: float = 0.0

    def reached(self, state: State) -> str:
        """Why this completed step ends the trajectory ('' when it does not)."""
        if self.pitch_limit_deg is not None and abs(state.theta_deg) > self.pitch_limit_deg:
            return (
                f"pitch {state.theta_deg:+.2f} deg beyond the limit of "
                f"{self.pitch_limit_deg:g} deg at t = {state.t_s:.4f} s"
            )
        if self.distance_m is not None and state.distance_m >= self.distance_m:
            return (
                f"distance {state.distance_m:.3f} m reached the limit of "
                f"{self.distance_m:g} m at t = {state.t_s:.4f} s"
            )
        if state.t_s >= self.time_s * (1.0 - _TIME_SLACK):
            return f"time {self.time_s:g} s reached"
        return ""


@dataclass(frozen=True)
class Evaluation:
    """Where the next loads are needed: the `number`th evaluation (0-based), stage `stage`
    of step `step`, at `state`, with the model at `pose`."""

    number: int
    step: int
    stage: int
    state: State
    pose: ModelPose


@dataclass(frozen=True)
class Taken:
    """What one evaluation's coefficients gave: the forces by origin, the derivative, the
    step completed by it (None when a stage within a step), and the end that step met."""

    evaluation: Evaluation
    coefficients: Coefficients
    forces: Forces
    derivative: tuple[float, ...]
    completed: State | None
    ended: str


class Stepper:
    def __init__(
        self, model: Model, carriage: ModelPose, method: Method, dt_s: float, ends: Ends
    ) -> None:
        self.model = model
        self.carriage = carriage
        self.ends = ends
        self.integrator = Integrator(method, release_state(carriage).vector(), dt_s)
        self.states: list[State] = [release_state(carriage)]  # every completed step
        self.evaluations = 0
        self.ended = ""

    @property
    def last(self) -> State:
        return self.states[-1]

    @property
    def pending(self) -> Evaluation:
        if self.ended:
            raise CtsCoreError(f"the trajectory has ended: {self.ended}")
        t, y = self.integrator.request()
        state = State.of(t, y)
        return Evaluation(
            self.evaluations,
            self.integrator.step,
            self.integrator.stage,
            state,
            model_pose(self.model, self.carriage, state),
        )

    def take(self, coefficients: Coefficients) -> Taken:
        """The loads of the pending evaluation, as coefficients."""
        evaluation = self.pending
        by_origin = forces(self.model, evaluation.state, coefficients)
        f = derivative(self.model, evaluation.state, by_origin.total)
        self.evaluations += 1
        completed: State | None = None
        if self.integrator.supply(f):
            completed = State.of(self.integrator.t_s, self.integrator.y)
            self.states.append(completed)
            self.ended = self.ends.reached(completed)
        return Taken(
            evaluation,
            coefficients,
            by_origin,
            tuple(float(v) for v in f),
            completed,
            self.ended,
        )

    def stop(self, reason: str) -> None:
        """End the trajectory here (a refused leg, the envelope, the operator)."""
        self.ended = reason

    def replay(self, taken: Sequence[Coefficients]) -> None:
        """Take these coefficients in order: the state a log of them describes."""
        for c in taken:
            self.take(c)


CoefficientModel = Callable[[ModelPose], Coefficients]


def fly(
    model: Model,
    carriage: ModelPose,
    method: Method,
    dt_s: float,
    ends: Ends,
    aerodynamics: CoefficientModel,
    accept: Callable[[ModelPose], str] | None = None,
) -> Stepper:
    """The whole trajectory offline: `aerodynamics` gives the coefficients at a model pose,
    `accept` says why a pose cannot be flown ('' when it can)."""
    stepper = Stepper(model, carriage, method, dt_s, ends)
    while not stepper.ended:
        evaluation = stepper.pending
        if accept is not None and evaluation.number > 0:
            why = accept(evaluation.pose)
            if why:
                stepper.stop(why)
                break
        stepper.take(aerodynamics(evaluation.pose))
    return stepper


def steps_for(ends: Ends, dt_s: float) -> int:
    """How many steps the time limit allows."""
    return max(1, math.ceil(ends.time_s / dt_s * (1.0 - _TIME_SLACK)))

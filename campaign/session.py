"""One session of `cts run`: the rig walked through the plan, point by point, operator in control.

Every operator answer and every outcome is a /cts/point message written
durably (flushed and fsynced) before the next move starts. Faults and Ctrl-C
stop the movers first, then ask. The caller owns the driver and the log and
closes both on every path out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cts_core.motion import move_time_one_s
from cts_core.steps import StepTargets, achieved_movers, movers_to_steps
from drivers.base import Driver
from drivers.errors import CorruptLink, DriverError, DriverFailed, LinkLost
from drivers.status import State

from .approach import Approach, nut_target_mm, waypoint
from .display import Display
from .execute import Attempt, Executor
from .inputs import Inputs
from .log_channels import CONDITIONS, POINT
from .log_writer import LogWriter, finite_or_none
from .measurement import PointResult, commanded_of, evaluate
from .operator import Answer, Decision, Operator, Recovery
from .plan import Plan, PlannedPoint
from .safety import MoveGate

HOME_TIMEOUT_S = 300.0
Movers3 = tuple[float, float, float]
_UNRECOVERABLE = (LinkLost, CorruptLink, DriverFailed)


@dataclass(frozen=True)
class RunOptions:
    sample_hz: float = 50.0
    stall_threshold_mm: float = 1.0
    approach: Approach = field(default_factory=Approach)  # Approach(0): no compensation


@dataclass
class Outcome:
    accepted: int = 0
    skipped: int = 0
    repeated: int = 0
    out_of_tolerance_accepted: int = 0
    aborted: bool = False
    reason: str = ""


class Aborted(Exception):
    """The campaign stops here; the reason is logged and shown."""


class UnsafeMove(Exception):
    """The safety gate refused a move; nothing was sent."""


@dataclass
class _Progress:
    done: int = 0
    total: int = 0
    left_s: float = 0.0
    current: PlannedPoint | None = None
    attempt: int = 0
    theta_deg: float | None = None
    pending_keys: set[tuple[str, int]] = field(default_factory=set)


class Session:
    def __init__(
        self,
        inputs: Inputs,
        plan: Plan,
        driver: Driver,
        log: LogWriter,
        operator: Operator,
        display: Display,
        options: RunOptions,
        done: set[tuple[str, int]] | None = None,
        attempts: dict[tuple[str, int], int] | None = None,
    ) -> None:
        self.inputs = inputs
        self.rig = inputs.rig
        self.plan = plan
        self.driver = driver
        self.log = log
        self.operator = operator
        self.display = display
        self.done = set(done or ())
        self.attempts = dict(attempts or {})
        self.outcome = Outcome()
        self.options = options
        self.gate = MoveGate(self.rig)
        self.executor = Executor(
            driver, self.rig, log, options.sample_hz, options.stall_threshold_mm, display.sample
        )
        todo = [p for p in plan.points if _key(p) not in self.done]
        self.progress = _Progress(
            total=len(todo),
            left_s=sum(p.move_s + p.point.settle_s for p in todo if p.ok) + plan.park_move_s,
            pending_keys={_key(p) for p in todo},
        )

    # --- the whole session ------------------------------------------------------------

    def run(self) -> Outcome:
        try:
            self._prepare()
            self.gate.prefetch(self._expected_moves())
            for run_points in _by_run(self.plan.points):
                self._run(run_points)
            self._go_park()
            self.log.event("finished", self._summary())
        except Aborted as exc:
            self._abort(str(exc))
        except DriverError as exc:  # outside a point: referencing, the reset of a fault
            self._stop_motion()
            self._abort(f"CTS fault ({type(exc).__name__}): {exc}; resume with --resume")
        except KeyboardInterrupt:
            self._stop_motion()
            self._abort("second Ctrl-C: aborted by the operator")
        return self.outcome

    def _summary(self) -> str:
        o = self.outcome
        return f"{o.accepted} accepted, {o.skipped} skipped, {o.repeated} repeated"

    def _abort(self, reason: str) -> None:
        self.outcome.aborted = True
        self.outcome.reason = reason
        current = self.progress.current
        if current is not None and _key(current) in self.progress.pending_keys:
            self._decide(current, self.progress.attempt, Answer(Decision.ABORTED, reason), None)
        self.log.event("aborted", reason, "error")

    # --- before any motion ------------------------------------------------------------

    def _prepare(self) -> None:
        status = self.driver.status()
        if status.state in (State.FAULT, State.ESTOP):
            if not self.operator.confirm(f"The CTS reports {status.fault.name}. Reset it?"):
                raise Aborted(f"the CTS is in {status.state.name} and was not reset")
            self.driver.reset_fault()
            status = self.driver.status()
        if status.state is State.UNREFERENCED:
            if not self.operator.confirm("The movers are not referenced. Home them now?"):
                raise Aborted("the movers are not referenced")
            self.log.event("home", "referencing the movers on the potentiometers")
            self.driver.home().wait(timeout_s=HOME_TIMEOUT_S)

    def _expected_moves(self) -> list[tuple[Movers3, Movers3, float]]:
        """Every move of the session if nothing goes wrong, as `_point` and `_go_park` make
        them, so that the gate can check them all in one batch."""
        rig, approach = self.rig, self.options.approach
        position = self.executor.position_mm()
        theta: float | None = None
        moves: list[tuple[Movers3, Movers3, float]] = []

        def go(target_mm: Movers3, steps: StepTargets, t: float) -> None:
            nonlocal position
            moves.append((position, target_mm, t))
            position = achieved_movers(steps, rig.steps_per_mm)  # as Status.steps_mm reads it

        for run_points in _by_run(self.plan.points):
            pending = [p for p in run_points if p.ok and _key(p) not in self.done]
            if not pending:
                continue
            t = pending[0].point.theta_deg
            if theta is not None and t != theta:
                go(rig.park_mm, movers_to_steps(rig.park_mm, rig.steps_per_mm), theta)
            theta = t
            for p in pending:
                via = waypoint(approach, position, p.movers_mm, every_axis=False)
                if via is not None:
                    go(via, movers_to_steps(via, rig.steps_per_mm), t)
                nut = nut_target_mm(approach, rig, p.movers_mm)
                go(p.movers_mm, movers_to_steps(nut, rig.steps_per_mm), t)
        if theta is not None:
            go(rig.park_mm, movers_to_steps(rig.park_mm, rig.steps_per_mm), theta)
        return moves

    # --- one run: one tunnel condition ------------------------------------------------

    def _run(self, points: list[PlannedPoint]) -> None:
        pending = [p for p in points if _key(p) not in self.done]
        for p in pending:
            if not p.ok:  # only with --skip-unsafe: logged, never moved to
                self._decide(
                    p,
                    self._next_attempt(p),
                    Answer(Decision.SKIPPED, f"refused by the plan: {p.reason}"),
                    None,
                )
        movable = [p for p in pending if p.ok]
        if not movable:
            return
        theta = self.progress.theta_deg
        if theta is not None and theta != movable[0].point.theta_deg:
            self._go_park()  # the sting tip is changed at park, as planned
        self._set_conditions(movable[0])
        for planned in movable:
            self._point(planned)

    def _set_conditions(self, first: PlannedPoint) -> None:
        p = first.point
        steps = []
        if self.progress.theta_deg != p.theta_deg:
            verb = "Mount" if self.progress.theta_deg is None else "Stop the tunnel and change"
            steps.append(f"{verb} the sting tip at theta = {p.theta_deg:g} deg.")
        steps.append(f"Set the tunnel to Mach {p.mach:g} at {p.pressure_bar:g} bar.")
        instruction = f"Run {p.run}: " + " ".join(steps)
        self.display.message(instruction)
        self.log.flush()
        if not self.operator.set_conditions(instruction):
            raise Aborted(f"the operator aborted at the conditions of run {p.run}")
        self.progress.theta_deg = p.theta_deg
        self.log.write_durable(
            CONDITIONS,
            {"run": p.run, "mach": p.mach, "pressure_bar": p.pressure_bar, "theta_deg": p.theta_deg,
             "operator": self.operator.name},
        )  # fmt: skip

    # --- one point: attempts until a final decision -------------------------------------

    def _next_attempt(self, planned: PlannedPoint) -> int:
        key = _key(planned)
        self.attempts[key] = self.attempts.get(key, 0) + 1
        return self.attempts[key]

    def _point(self, planned: PlannedPoint) -> None:
        self.progress.current = planned
        while True:
            attempt = self._next_attempt(planned)
            self.progress.attempt = attempt
            answer = self._attempt(planned, attempt)
            if answer.decision is Decision.REPEATED:
                self.outcome.repeated += 1
                continue
            if answer.decision is Decision.ABORTED:  # already logged for this point
                self.progress.current = None
                raise Aborted(answer.note or "aborted by the operator")
            break
        self.progress.current = None
        self.progress.done += 1
        self.progress.left_s -= planned.move_s + planned.point.settle_s

    def _attempt(self, planned: PlannedPoint, attempt: int) -> Answer:
        """Move, measure, ask; on a fault or Ctrl-C stop first, then ask what to do."""
        where = f"{planned.point.run} point {planned.point.index}"
        try:
            result = self._measure(planned, attempt)
        except KeyboardInterrupt:
            self._stop_motion()
            self.log.event("interrupt", f"Ctrl-C at {where}: movers stopped", "warning")
            problem = "Interrupted: the movers are stopped (Ctrl-C again aborts)."
            return self._after_problem(planned, attempt, problem)
        except UnsafeMove as exc:
            self.log.event("refused", f"{where}: move refused: {exc}", "error")
            return self._after_problem(planned, attempt, f"MOVE REFUSED: {exc}. Nothing moved.")
        except DriverError as exc:
            self._stop_motion()
            kind = type(exc).__name__
            self.log.event("fault", f"{where}: {kind}: {exc}", "error")
            problem = f"FAULT ({kind}): {exc}. The movers are stopped."
            if isinstance(exc, _UNRECOVERABLE):
                # Nothing more can be sent on this link: no question, the campaign stops here.
                answer = Answer(Decision.ABORTED, f"{problem} Resume the campaign with --resume.")
                self.display.message(answer.note)
                self._decide(planned, attempt, answer, None)
                return answer
            return self._after_problem(planned, attempt, problem)
        self.display.point_measured(result)
        if self.operator.interactive:
            self.log.flush()  # the samples are on disk before we wait for a person
        answer = self.operator.review(result)
        if answer.decision is Decision.ACCEPTED and not result.in_tolerance:
            self.outcome.out_of_tolerance_accepted += 1
        self._decide(planned, attempt, answer, result)
        return answer

    def _after_problem(self, planned: PlannedPoint, attempt: int, problem: str) -> Answer:
        """Retry, skip or abort; retrying or going on first resets the CTS (and homes it)."""
        self.display.message(problem)
        choice = self.operator.recover(problem)
        if choice is Recovery.ABORT:
            answer = Answer(Decision.ABORTED, problem)
        elif not self._recover_driver():
            answer = Answer(Decision.ABORTED, f"{problem} The CTS could not be reset.")
        elif choice is Recovery.RETRY:
            answer = Answer(Decision.REPEATED, f"retried after: {problem}")
        else:
            answer = Answer(Decision.SKIPPED, problem)
        self._decide(planned, attempt, answer, None)
        return answer

    def _measure(self, planned: PlannedPoint, attempt: int) -> PointResult:
        p = planned.point
        at = Attempt(p.run, p.index, attempt, p.theta_deg)
        self.display.point_started(
            planned, attempt, self.progress.done + 1, self.progress.total, self.progress.left_s
        )
        target = planned.movers_mm
        approach = self.options.approach
        spm = self.rig.steps_per_mm
        start = self.executor.position_mm()
        via = waypoint(approach, start, target, every_axis=attempt > 1)
        move_s = 0.0
        if via is not None:
            move_s += self._move_to(via, movers_to_steps(via, spm), p.theta_deg, at, start)
            start = None  # wherever that leg ended
        nut = nut_target_mm(approach, self.rig, target)
        move_s += self._move_to(target, movers_to_steps(nut, spm), p.theta_deg, at, start)
        samples = self.executor.settle(p.settle_s, at)
        return evaluate(self.rig, planned, attempt, samples, move_s, p.settle_s)

    def _move_to(
        self,
        target_mm: Movers3,
        target_steps: StepTargets,
        theta_deg: float,
        at: Attempt,
        start: Movers3 | None = None,
    ) -> float:
        """One checked move from where the movers are (`start` if just read); returns seconds."""
        start = start or self.executor.position_mm()
        check = self.gate.check(start, target_mm, theta_deg)
        if not check.ok:
            raise UnsafeMove(check.reason)
        delta = tuple(t - s for t, s in zip(target_mm, start, strict=True))
        expected_s = move_time_one_s(delta, self.rig.speed_limits_mm_s, self.rig.accel_limits_mm_s2)
        return self.executor.move(target_steps, at, expected_s)

    def _go_park(self) -> None:
        """To the park position (before a theta change, and at the end), along a checked path."""
        if self.progress.theta_deg is None:
            return  # nothing moved in this session
        park = self.rig.park_mm
        steps = movers_to_steps(park, self.rig.steps_per_mm)
        self.display.message("Moving to the park position.")
        at = Attempt("park", 0, 0, self.progress.theta_deg)
        try:
            self._move_to(park, steps, self.progress.theta_deg, at)
        except (DriverError, UnsafeMove) as exc:
            self._stop_motion()
            self.log.event("fault", f"move to park: {exc}", "error")
            raise Aborted(
                f"could not reach the park position: {exc}; the movers are stopped"
            ) from None

    def _decide(
        self, planned: PlannedPoint, attempt: int, answer: Answer, result: PointResult | None
    ) -> None:
        p = planned.point
        error = None if result is None or result.error is None else result.error.as_json()
        self.log.write_durable(
            POINT,
            {
                "run": p.run, "index": p.index, "repeat": p.repeat, "point": p.point,
                "attempt": attempt, "decision": answer.decision.value,
                "mach": p.mach, "pressure_bar": p.pressure_bar, "theta_deg": p.theta_deg,
                "commanded": _finite(commanded_of(planned).as_json()),
                "measured": _measured(result),
                "error": error,
                "in_tolerance": None if result is None else result.in_tolerance,
                "note": answer.note, "operator": self.operator.name, "reason": planned.reason,
                "move_s": 0.0 if result is None else result.move_s,
                "settle_s": 0.0 if result is None else result.settle_s,
            },
        )  # fmt: skip
        if answer.decision is Decision.ACCEPTED:
            self.outcome.accepted += 1
        elif answer.decision is Decision.SKIPPED:
            self.outcome.skipped += 1
        if answer.decision in (Decision.ACCEPTED, Decision.SKIPPED):
            self.done.add(_key(planned))
            self.progress.pending_keys.discard(_key(planned))

    # --- stopping and recovering --------------------------------------------------------

    def _stop_motion(self) -> None:
        """Controlled stop; if even that fails, the emergency stop."""
        try:
            self.driver.stop()
        except (DriverError, KeyboardInterrupt):
            try:
                self.driver.estop()
            except DriverError:
                pass

    def _recover_driver(self) -> bool:
        """Clear the fault (and the host's latch) and reference again if the rig lost it."""
        try:
            status = self.driver.reset_fault()
            if status.state is State.UNREFERENCED:
                self.log.event("home", "referencing again after the fault")
                self.driver.home().wait(timeout_s=HOME_TIMEOUT_S)
            return True
        except DriverError as exc:
            self.log.event("fault", f"reset failed: {exc}", "error")
            return False


def _key(planned: PlannedPoint) -> tuple[str, int]:
    return (planned.point.run, planned.point.index)


def _measured(result: PointResult | None) -> dict[str, float] | None:
    return None if result is None or result.measured is None else result.measured.as_json()


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: finite_or_none(v) for k, v in values.items()}


def _by_run(points: tuple[PlannedPoint, ...]) -> list[list[PlannedPoint]]:
    groups: list[list[PlannedPoint]] = []
    for p in points:
        if not groups or groups[-1][0].point.run != p.point.run:
            groups.append([])
        groups[-1].append(p)
    return groups

"""One session of `cts run`: the rig walked along the route, point by point, operator in control.

The session executes the legs of a route (campaign.planning.route) made from
where the movers really are, with the same function that made the plan. When
reality departs from it (a repeat, a retry after a fault, a skip, a leg cut
short), it makes a new route from the movers' real step counts and checks it
before anything moves. The move gate (cts_core.gate) checks every leg once
more right before it is sent: the last line of defence, which on a clean
campaign answers from the route's own checks.

Every operator answer and every outcome is a /cts/point message written
durably (flushed and fsynced) before the next move starts. Faults and Ctrl-C
stop the movers first, then ask. The caller owns the driver and the log and
closes both on every path out.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from campaign.interrupts import MACHINE, AbortSignal, checkpoint, shielded, waiting
from campaign.log import (
    CONDITIONS,
    OUTCOME_METADATA,
    POINT,
    Flown,
    LogFailed,
    LogWriter,
    finite_or_none,
)
from campaign.output import estimate, wall_time_s
from campaign.planning import (
    Approach,
    Inputs,
    Leg,
    Plan,
    PlannedPoint,
    PointKey,
    Route,
    Stops,
    plan_route,
)
from campaign.runner.display import Display
from campaign.runner.execute import Attempt, Executor, Tally
from campaign.runner.measurement import PointResult, commanded_of, evaluate
from campaign.runner.operator import Action, Answer, Decision, Operator, Recovery
from campaign.runner.progress import pose_text
from campaign.steps import STEP_KINDS, SessionSteps, StepContext, StepKind
from cts_core.gate import MoveGate
from drivers.base import Driver
from drivers.errors import CorruptLink, DriverError, DriverFailed, LinkLost
from drivers.status import State, Status, steps_tuple
from drivers.timeouts import HOME_TIMEOUT_S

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
    refused: bool = False  # the route from where the movers were was unsafe: nothing moved
    reason: str = ""
    log_failed: LogFailed | None = None  # the disk refused a log write: the session stopped
    saved: int = 0  # decisions written durably by this session
    last_saved: str = ""  # the last of them ("R1 point 2: accepted")


class Aborted(Exception):
    """The campaign stops here; the reason is logged and shown. `park`: the operator
    chose to end with the movers at park (a checked move) rather than where they are."""

    def __init__(self, reason: str, park: bool = False) -> None:
        super().__init__(reason)
        self.park = park


class RouteRefused(Aborted):
    """The route from where the movers are is unsafe before anything moved."""


class UnsafeMove(Exception):
    """The route or the safety gate refused a move; nothing was sent."""


@dataclass
class _Progress:
    done: int = 0
    total: int = 0
    current: PlannedPoint | None = None
    attempt: int = 0
    theta_deg: float | None = None  # the sting tip mounted (None: not yet asked for)
    run: str | None = None  # the run whose tunnel conditions are set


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
        gate: MoveGate | None = None,
        acquired: dict[tuple[str, int], tuple[int, bool]] | None = None,
        steps: Sequence[StepKind] = STEP_KINDS,
        trajectories: dict[tuple[str, int], Flown] | None = None,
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
        self.gate = gate or MoveGate(self.rig)
        self.executor = Executor(
            driver, self.rig, log, options.sample_hz, options.stall_threshold_mm, display.sample
        )
        # What is left to do, in the plan's visiting order; a point leaves it once decided.
        self._pending = [p for p in plan.points if p.ok and _key(p) not in self.done]
        self._planned = {_key(p): p for p in plan.points}
        self._pending_settle_s = sum(p.point.settle_s for p in self._pending)
        self.route = Route(legs=())
        self._left_move_s: list[float] = [0.0]  # move time from leg i of the route to its end
        self.progress = _Progress(total=len(self._pending))
        # The steps of each settled point: the tunnel's conditions, its data acquisition, ...
        context = StepContext(inputs.matrix.campaign, log, operator, display, acquired or {})
        self.tunnel = SessionSteps(context, steps)
        # What earlier sessions flew of each captive trajectory (campaign.log.Prior).
        self.trajectories = dict(trajectories or {})

    # --- the whole session ------------------------------------------------------------

    def run(self, announce: Callable[[Session], None] | None = None) -> Outcome:
        """The whole session; `announce` is called once the route from the real position
        is made and checked, before anything moves (the banner with the time to go).

        Ctrl-C and SIGTERM follow campaign.interrupts: whatever pair of them lands
        wherever, the session ends with its `aborted` or `finished` event written.
        """
        with MACHINE.installed():
            try:
                self._run(announce)
            except LogFailed as exc:
                # Nothing more can be logged: stop, and let the caller say what was saved.
                MACHINE.aborting("the log could not be written")
                self._stop_motion()
                self.outcome.aborted = True
                self.outcome.log_failed = exc
                self.outcome.reason = f"the log could not be written: {exc.cause.strerror or exc}"
        return self.outcome

    def _run(self, announce: Callable[[Session], None] | None) -> None:
        try:
            with waiting():  # a reset or homing may take long: Ctrl-C stops it at once
                self._prepare()
            self._skip_refused()
            self._reroute(again=self._resumed_attempt())
            self._refuse_unsafe_start()
            if announce is not None:
                announce(self)
            self._walk()
            checkpoint()  # a signal that came after the last move still ends the session
            self.log.event("finished", self._summary())
            self._ended("completed", "")
        except RouteRefused as exc:
            self.outcome.refused = True
            self._abort(str(exc))
        except Aborted as exc:
            if exc.park:
                self._park_on_abort()
            self._abort(str(exc))
        except DriverError as exc:  # outside a point: referencing, the reset of a fault
            self._stop_motion()
            self._abort(f"CTS fault ({type(exc).__name__}): {exc}; resume with --resume")
        except (KeyboardInterrupt, AbortSignal):
            self._stop_motion()
            self._abort(MACHINE.abort_reason("Ctrl-C: aborted by the operator"))
        except OSError as exc:  # the terminal or stdout is gone (EPIPE, EIO): nobody sees it
            self._stop_motion()
            self._abort(f"the terminal or stdout was lost ({exc.strerror or exc}): aborted")

    def left_s(self) -> float:
        """Rig time still to come: every leg of the route from here, and every settle."""
        return self._left_move_s[0] + self._pending_settle_s

    def _summary(self) -> str:
        o = self.outcome
        return f"{o.accepted} accepted, {o.skipped} skipped, {o.repeated} repeated"

    def _abort(self, reason: str) -> None:
        MACHINE.aborting(reason)  # from here every signal is ignored: the log gets its end
        self.outcome.aborted = True
        self.outcome.reason = reason
        current = self.progress.current
        if current is not None and _key(current) not in self.done:
            answer = Answer(Decision.ABORTED, reason=reason)
            self._decide(current, self.progress.attempt, answer, None)
        self.log.event("aborted", reason, "error")
        self._ended("aborted", reason)

    def _ended(self, how: str, cause: str) -> None:
        """The log's closing record (MCAP metadata `cts.outcome`): how the session ended
        and what is left, fsynced, so that a reader never has to infer it."""
        o = self.outcome
        with shielded():
            self.log.metadata(
                OUTCOME_METADATA,
                {
                    "ended": how,
                    "cause": cause,
                    "accepted": str(o.accepted),
                    "skipped": str(o.skipped),
                    "repeated": str(o.repeated),
                    "not_done": str(len(self._pending)),
                },
            )
            self.log.flush(durable=True)

    # --- before any motion ------------------------------------------------------------

    def _prepare(self) -> None:
        status = self.driver.status()
        if status.state in (State.FAULT, State.ESTOP):
            status = self._reset(status, "before the campaign")
        if status.state is State.UNREFERENCED:
            self._home("before the campaign")

    def _skip_refused(self) -> None:
        """Points the plan refused (only with --skip-unsafe): logged as skipped, never moved to."""
        for p in self.plan.points:
            if not p.ok and _key(p) not in self.done:
                answer = Answer(Decision.SKIPPED, reason=f"refused by the plan: {p.reason}")
                self._decide(p, self._next_attempt(p), answer, None)

    def _refuse_unsafe_start(self) -> None:
        """From where the movers are, the route must be as safe as the plan: else nothing moves."""
        problems = [f"{k[0]} point {k[1]}: {r.reason}" for k, r in self.route.refused.items()]
        problems += list(self.route.problems)
        if problems:
            raise RouteRefused(
                f"from where the movers are, the route is refused: {problems[0]}; nothing moved"
            )

    # --- the route --------------------------------------------------------------------

    def _reroute(self, again: bool) -> None:
        """A new route from the movers' real step counts through every pending point.

        `again`: the first pending point is attempted again, so its movers back off
        first. Every leg is checked (by the shared gate) before anything moves.
        """
        stops = Stops.build(
            keys=[_key(p) for p in self._pending],
            theta_deg=[p.point.theta_deg for p in self._pending],
            target_mm=[p.movers_mm for p in self._pending],
            allowed=[True] * len(self._pending),
            again=[again and k == 0 for k in range(len(self._pending))],
        )
        start = self.executor.position_steps()
        self.route = plan_route(
            stops, self.rig, self.options.approach, start, self.progress.theta_deg, self.gate
        )
        left = [0.0]
        for leg in reversed(self.route.legs):
            left.append(left[-1] + leg.move_s)
        self._left_move_s = left[::-1]

    def _resumed_attempt(self) -> bool:
        """Whether the next point was attempted before (in an earlier session): then it is
        approached again, every mover backing off first, as for a repeat."""
        return bool(self._pending) and self.attempts.get(_key(self._pending[0]), 0) >= 1

    def _walk(self) -> None:
        """Execute the route leg by leg; re-route wherever the movers are not where it starts."""
        i = 0
        while True:
            refused = self._next_refused()
            if refused is not None:
                # A new route refused the next point: never skipped silently, the operator
                # is told why and decides (retry, skip, abort), as for any refused move.
                self._visit(refused)
                i = self._index_after(_key(refused))
                continue
            if i >= len(self.route.legs):
                return
            leg = self.route.legs[i]
            if leg.start_steps != self.executor.position_steps():
                self._reroute(again=self._resumed_attempt())
                i = 0
                continue
            if leg.point is None:
                self._park_leg(leg, i)
                i += 1
                continue
            planned = self._planned[leg.point]
            self._visit(planned)
            i = self._index_after(_key(planned))

    def _next_refused(self) -> PlannedPoint | None:
        """The next pending point, if the current route refuses it."""
        if self._pending and _key(self._pending[0]) in self.route.refused:
            return self._pending[0]
        return None

    def _visit(self, planned: PlannedPoint) -> None:
        """One point until its final decision; its run's conditions first if they change."""
        if self.progress.run != planned.point.run:
            self._set_conditions(planned)
        self._point(planned)

    def _index_after(self, key: PointKey) -> int:
        """Where the walk goes on after a decided point: after its legs, if the movers are
        where they end; else a new route from where they are."""
        legs = self.route.by_point.get(key)
        if legs and legs[-1].end_steps == self.executor.position_steps():
            return legs[-1].seq + 1
        self._reroute(again=False)
        return 0

    def _legs_for(self, planned: PlannedPoint, attempt: int) -> tuple[tuple[Leg, ...], int]:
        """The legs of this attempt (a new route when the movers are not where the current
        one starts the point, or for a repeated attempt) and where they start in the route."""
        key = _key(planned)
        legs = self.route.by_point.get(key)
        if attempt > 1 or not legs or legs[0].start_steps != self.executor.position_steps():
            self._reroute(again=attempt > 1)
            legs = self.route.by_point.get(key)
        refusal = self.route.refused.get(key)
        if refusal is not None or not legs:
            raise UnsafeMove(refusal.reason if refusal else "no route to this point")
        return legs, legs[0].seq

    def _park_leg(self, leg: Leg, i: int) -> None:
        """To the park position (before a theta change, and at the end), along a checked leg."""
        what = "for the sting change" if leg.purpose == "theta-change" else "at the end"
        left = estimate(self._left_move_s[i], self.driver.time_base)
        self.display.message(f"Moving to the park position {what}; about {left} of moves left.")
        at = Attempt("park", 0, 0, leg.theta_deg)
        try:
            self._move(leg, at, Tally())
        except (DriverError, UnsafeMove) as exc:
            self._stop_motion()
            self.log.event("fault", f"move to park: {exc}", "error")
            raise Aborted(
                f"could not reach the park position: {exc}; the movers are stopped"
            ) from None

    def _move(self, leg: Leg, at: Attempt, tally: Tally) -> None:
        """One leg, after the gate's last check from the real step counts."""
        start = self.executor.position_steps()
        check = self.gate.check(start, leg.end_steps, leg.theta_deg)
        if start != leg.start_steps or not check.ok:
            # Never expected on a clean campaign: the route is made from these counts.
            raise UnsafeMove(check.reason or f"the movers are at {start}, not {leg.start_steps}")
        self.executor.move(leg, at, tally)

    # --- one run: one tunnel condition ------------------------------------------------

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
        with waiting():
            answered = self.operator.set_conditions(instruction)
        if not answered:
            raise Aborted(f"the operator aborted at the conditions of run {p.run}")
        self.progress.theta_deg = p.theta_deg
        self.progress.run = p.run
        self.log.write_durable(
            CONDITIONS,
            {
                "run": p.run,
                "mach": p.mach,
                "pressure_bar": p.pressure_bar,
                "theta_deg": p.theta_deg,
                "operator": self.operator.name,
            },
        )

    # --- one point: attempts until a final decision -------------------------------------

    def _next_attempt(self, planned: PlannedPoint) -> int:
        key = _key(planned)
        self.attempts[key] = self.attempts.get(key, 0) + 1
        return self.attempts[key]

    def _point(self, planned: PlannedPoint) -> None:
        self.progress.current = planned
        if planned.point.trajectory is not None:
            from campaign.runner.trajectory import Flight  # it builds on this module

            Flight(self, planned, self.trajectories.get(_key(planned))).fly()
            self.progress.current = None
            self.progress.done += 1
            return
        while True:
            attempt = self._next_attempt(planned)
            self.progress.attempt = attempt
            answer = self._attempt(planned, attempt)
            if answer.decision is Decision.REPEATED:
                self.outcome.repeated += 1
                continue
            if answer.decision is Decision.ABORTED:  # already logged for this point
                self.progress.current = None
                raise Aborted(answer.reason or "aborted by the operator", park=answer.park)
            break
        self.progress.current = None
        self.progress.done += 1

    def _attempt(self, planned: PlannedPoint, attempt: int) -> Answer:
        """Move, measure, ask; on a fault or Ctrl-C stop first, then ask what to do."""
        where = f"{planned.point.run} point {planned.point.index}"
        tally = Tally()
        try:
            result = self._measure(planned, attempt, tally)
        except KeyboardInterrupt:
            MACHINE.interrupted()  # from here a second Ctrl-C aborts
            self._stop_motion()
            self.log.event("interrupt", f"Ctrl-C at {where}: movers stopped", "warning")
            problem = "Interrupted: the movers are stopped (Ctrl-C again aborts)."
            return self._after_problem(planned, attempt, problem, tally)
        except UnsafeMove as exc:
            self.log.event("refused", f"{where}: move refused: {exc}", "error")
            problem = f"MOVE REFUSED: {exc}. Nothing moved."
            return self._after_problem(planned, attempt, problem, tally)
        except DriverError as exc:
            self._stop_motion()
            kind = type(exc).__name__
            self.log.event("fault", f"{where}: {kind}: {exc}", "error")
            problem = f"FAULT ({kind}): {exc}. The movers are stopped."
            if isinstance(exc, _UNRECOVERABLE):
                # Nothing more can be sent on this link: no question, the campaign stops here.
                answer = Answer(
                    Decision.ABORTED, reason=f"{problem} Resume the campaign with --resume."
                )
                self.display.message(answer.reason)
                self._decide(planned, attempt, answer, None, tally)
                return answer
            return self._after_problem(planned, attempt, problem, tally)
        self.display.point_measured(result)
        ended = self.tunnel.at_point(result, "every-attempt").end  # before the operator decides
        if ended is not None:
            self._decide(planned, attempt, ended, result, tally)
            return ended
        if self.operator.interactive:
            self.log.flush()  # the samples are on disk before we wait for a person
        with waiting():
            answer = self.operator.review(result)
        if answer.decision is Decision.ACCEPTED:
            answer = self.tunnel.at_point(result, "accepted-only").end or answer
        if answer.decision is Decision.ACCEPTED and not result.in_tolerance:
            self.outcome.out_of_tolerance_accepted += 1
        self._decide(planned, attempt, answer, result, tally)
        return answer

    def _after_problem(
        self, planned: PlannedPoint, attempt: int, problem: str, tally: Tally
    ) -> Answer:
        """Retry, skip or abort; retrying or going on first resets the CTS (and homes it)."""
        self.display.message(problem)
        self.display.message(self._where(planned.point.theta_deg))
        with waiting():
            choice = self.operator.recover(problem)
        if choice in (Recovery.ABORT, Recovery.ABORT_AND_PARK):
            park = choice is Recovery.ABORT_AND_PARK
            answer = Answer(Decision.ABORTED, reason=problem, park=park)
        elif failed := self._recover():
            answer = Answer(Decision.ABORTED, reason=f"{problem} {failed}")
        elif choice is Recovery.RETRY:
            answer = Answer(Decision.REPEATED, reason=f"retried after: {problem}")
        else:
            answer = Answer(Decision.SKIPPED, reason=problem)
        self._decide(planned, attempt, answer, None, tally)
        if answer.decision is not Decision.ABORTED:
            MACHINE.handled()  # the operator answered: the next Ctrl-C is a first one
        return answer

    def _measure(self, planned: PlannedPoint, attempt: int, tally: Tally) -> PointResult:
        p = planned.point
        at = Attempt(p.run, p.index, attempt, p.theta_deg)
        started = time.monotonic()
        legs, first = self._legs_for(planned, attempt)
        self.display.point_started(
            planned,
            attempt,
            self.progress.done + 1,
            self.progress.total,
            wall_time_s(self._left_move_s[first] + self._pending_settle_s, self.driver.time_base),
        )
        for leg in legs:
            self._move(leg, at, tally)
        samples = self.executor.settle(p.settle_s, at)
        wall_s = time.monotonic() - started
        return evaluate(self.rig, planned, attempt, samples, tally.move_s, wall_s, p.settle_s)

    def _decide(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult | None,
        tally: Tally | None = None,
    ) -> None:
        # Whole or not at all: a decision logged but not counted would be logged again.
        with shielded():
            self._record(planned, attempt, answer, result, tally)

    def _record(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult | None,
        tally: Tally | None,
    ) -> None:
        p = planned.point
        # A skipped point has no measurement to analyse and no verdict: null, never 0 or true
        # (its samples stay on /cts/samples).
        verdict = None if answer.decision is Decision.SKIPPED else result
        error = None if verdict is None or verdict.error is None else verdict.error.as_json()
        moved = tally or Tally()
        self.log.write_durable(
            POINT,
            {
                "run": p.run,
                "index": p.index,
                "repeat": p.repeat,
                "point": p.point,
                "attempt": attempt,
                "decision": answer.decision.value,
                "mach": p.mach,
                "pressure_bar": p.pressure_bar,
                "theta_deg": p.theta_deg,
                "commanded": _finite(commanded_of(planned).as_json()),
                "measured": _measured(verdict),
                "error": error,
                "in_tolerance": None if verdict is None else verdict.in_tolerance,
                "note": answer.note,
                "operator": self.operator.name,
                "mode": "interactive" if self.operator.interactive else "auto",
                "reason": answer.reason or planned.reason,
                "move_s": moved.move_s,
                "wall_s": moved.wall_s if result is None else result.wall_s,
                "settle_s": 0.0 if result is None else result.settle_s,
            },
        )
        self.outcome.saved += 1
        self.outcome.last_saved = f"{p.run} point {p.index}: {answer.decision.value}"
        if answer.decision is Decision.ACCEPTED:
            self.outcome.accepted += 1
        elif answer.decision is Decision.SKIPPED:
            self.outcome.skipped += 1
        if answer.decision in (Decision.ACCEPTED, Decision.SKIPPED):
            key = _key(planned)
            self.done.add(key)
            # By its key: a trajectory decides its point with the pose it ended at.
            left = [q for q in self._pending if _key(q) == key]
            for q in left:
                self._pending.remove(q)
                self._pending_settle_s -= q.point.settle_s

    # --- what a captive trajectory uses (campaign.runner.trajectory) ---------------------

    def move_leg(self, leg: Leg, at: Attempt, tally: Tally) -> None:
        """One leg, after the gate's last check from the real step counts."""
        self._move(leg, at, tally)

    def stop_motion(self) -> None:
        self._stop_motion()

    def recover_driver(self) -> str:
        """The reset (and homing) after a fault, each on the operator's word; '' once done."""
        return self._recover()

    def decide(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult | None,
        tally: Tally | None = None,
    ) -> None:
        """The point's decision, durable (whole or not at all)."""
        self._decide(planned, attempt, answer, result, tally)

    # --- stopping and recovering --------------------------------------------------------

    def _stop_motion(self) -> None:
        """Controlled stop; if even that fails, the emergency stop. No signal cuts it short:
        a second Ctrl-C during the stop aborts once the movers are stopped."""
        self.executor.forget_position()
        with shielded():
            try:
                self.driver.stop()
            except (DriverError, KeyboardInterrupt):  # KeyboardInterrupt: no handler installed
                try:
                    self.driver.estop()
                except DriverError:
                    pass

    def _where(self, theta_deg: float) -> str:
        """Where the rig is now, for the operator before a question after a stop: the pose
        the potentiometers give and the clearance of the standing pose to the nearest part."""
        try:
            status = self.driver.status()
        except DriverError as exc:
            return f"Where the rig is cannot be read: {exc}"
        pose = pose_text(self.rig, status.pot_mm(self.rig), theta_deg)
        check = self.gate.check_positions([(steps_tuple(status.steps), theta_deg)])[0]
        clear = (
            f"{check.min_clearance_mm:.1f} mm clear of the nearest part ({check.nearest})"
            if check.ok
            else check.reason
        )
        return f"The rig is at {pose} (potentiometers); {clear}."

    def _park_on_abort(self) -> None:
        """The operator aborted choosing park: one checked route from where the movers are
        to park, no point on it. A refusal or a fault leaves them where they are."""
        try:
            start = self.executor.position_steps()
            empty = Stops.build(keys=[], theta_deg=[], target_mm=[], allowed=[])
            route = plan_route(
                empty, self.rig, self.options.approach, start, self.progress.theta_deg, self.gate
            )
            legs = [leg for leg in route.legs if leg.point is None]
            if route.problems or not legs:
                why = "; ".join(route.problems) or "no route to park"
                self.log.event("refused", f"park after the abort refused: {why}", "error")
                self.display.message(f"Park refused ({why}): the movers stay where they are.")
                return
            self.log.event("park", f"to park after the abort ({self._decided()})")
            for leg in legs:
                self._move(leg, Attempt("park", 0, 0, leg.theta_deg), Tally())
        except (DriverError, UnsafeMove, KeyboardInterrupt, AbortSignal) as exc:
            self._stop_motion()
            self.log.event("fault", f"park after the abort stopped: {exc}", "error")
            self.display.message(f"The move to park stopped ({exc}); the movers are stopped.")

    def _recover(self) -> str:
        """The reset (and homing) after a problem, '' once done, else why not; Ctrl-C there
        aborts at once."""
        with waiting():
            return self._recover_driver()

    def _recover_driver(self) -> str:
        """Clear the fault (and the host's latch) and reference again if the rig lost it,
        each on the operator's word; '' once done, else why the CTS is not recovered."""
        self.executor.forget_position()
        try:
            status = self.driver.status()
            if status.state in (State.FAULT, State.ESTOP):
                status = self._reset(status, "after the fault")
            else:  # a controlled stop: only the host's latch, if any, to clear
                self.log.event("reset", f"clearing the host's latch ({self._decided()})")
                status = self.driver.reset_fault()
            if status.state is State.UNREFERENCED:
                self._home("again after the fault")
            return ""
        except Aborted as exc:  # the operator would not: a sentence after the problem's
            reason = str(exc)
            return f"{reason[:1].upper()}{reason[1:]}."
        except DriverError as exc:
            self.log.event("fault", f"reset failed: {exc}", "error")
            return "The CTS could not be reset."

    def _reset(self, status: Status, when: str) -> Status:
        """Reset a fault or an e-stop on the operator's deliberate word, logged first with
        who decided it (the log holds the decision even if the reset fails)."""
        what = f"{status.state.name} ({status.fault.name})"
        if not self.operator.permit(Action.RESET, f"The CTS reports {what}."):
            raise Aborted(self._refusal(f"the CTS is in {what} and was not reset", Action.RESET))
        self.log.event("reset", f"resetting the CTS from {what} {when} ({self._decided()})")
        return self.driver.reset_fault()

    def _home(self, when: str) -> None:
        """Reference the movers on the operator's deliberate word, logged with who decided."""
        if not self.operator.permit(Action.HOME, "The movers are not referenced."):
            raise Aborted(self._refusal("the movers are not referenced", Action.HOME))
        self.log.event(
            "home", f"referencing the movers on the potentiometers {when} ({self._decided()})"
        )
        self.driver.home().wait(timeout_s=HOME_TIMEOUT_S)

    def _decided(self) -> str:
        auto = "" if self.operator.interactive else " (--yes)"
        return f"decided by {self.operator.name}{auto}"

    def _refusal(self, what: str, action: Action) -> str:
        """Why the session stops; under --yes, also how a person does what it would not."""
        if self.operator.interactive:
            return what
        how = {
            Action.RESET: "reset it at the terminal: cts run without --yes, and type 'reset'",
            Action.HOME: "home them with cts home, or cts run without --yes and type 'home'",
        }[action]
        return f"{what}: --yes never does that without a person; {how}"


def _key(planned: PlannedPoint) -> tuple[str, int]:
    return (planned.point.run, planned.point.index)


def _measured(result: PointResult | None) -> dict[str, float] | None:
    return None if result is None or result.measured is None else result.measured.as_json()


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: finite_or_none(v) for k, v in values.items()}

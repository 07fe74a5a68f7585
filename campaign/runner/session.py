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

The pieces it is made of, each reusable by another way of walking the rig (a
captive trajectory, campaign.runner.trajectory, uses them all): `moving.GatedMover`
(a leg through the gate and moved;
settling and measuring), `campaign.steps.SessionSteps` (a point's steps),
`ledger.Ledger` (a decision recorded durably, and what is left to do) and
`recovery.RigRecovery` (stopping, resetting and homing, park after an abort).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from campaign.interrupts import MACHINE, AbortSignal, checkpoint, shielded, waiting
from campaign.log import CONDITIONS, OUTCOME_METADATA, Flown, LogFailed, LogWriter
from campaign.output import estimate, wall_time_s
from campaign.planning import (
    Approach,
    Inputs,
    Leg,
    Plan,
    PlannedPoint,
    Route,
    Stops,
    plan_route,
)
from campaign.runner.display import Display
from campaign.runner.execute import Attempt, Executor, Tally
from campaign.runner.ledger import Ledger
from campaign.runner.ledger import Outcome as Outcome
from campaign.runner.measurement import PointResult
from campaign.runner.moving import GatedMover, UnsafeMove
from campaign.runner.operator import Answer, Decision, Operator, Recovery
from campaign.runner.recovery import Aborted, RigRecovery
from campaign.steps import STEP_KINDS, SessionSteps, StepContext, StepKind
from cts_core.gate import MoveGate
from drivers.base import Driver
from drivers.errors import (
    CorruptLink,
    DriverError,
    DriverFailed,
    LinkLost,
    NotController,
    SequenceOutOfStep,
)
from schemas.expand import PointKey

# Nothing more can be sent on the link after these (the driver is latched: reconnect).
_UNRECOVERABLE = (LinkLost, CorruptLink, DriverFailed, SequenceOutOfStep, NotController)


@dataclass(frozen=True)
class RunOptions:
    sample_hz: float = 50.0
    stall_threshold_mm: float = 1.0
    approach: Approach = field(default_factory=Approach)  # Approach(0): no compensation


class RouteRefused(Aborted):
    """The route from where the movers are is unsafe before anything moved."""


@dataclass
class _Progress:
    done: int = 0
    total: int = 0
    current: PlannedPoint | None = None
    attempt: int = 0
    theta_deg: float | None = None  # the sting tip mounted (None: not yet asked for)
    run: str | None = None  # the run whose tunnel conditions are set


class Session:
    """One session of a campaign: the plan's pending points walked along a route from
    where the movers are, each attempt moved, settled, measured, its steps run and its
    decision recorded; re-routed whenever the movers are not where the route goes on.

    `run()` is the whole session and returns its `Outcome`; `left_s()` the rig time
    still to come. `done` and `attempts` come from the logs it resumes (every point
    decided for good, and the attempts so far at each), as does `acquired` (the
    acquisitions so far, for the `acquire` step); `steps` are the kinds of step a point
    may run (campaign.steps). The caller owns the driver and the log.
    """

    def __init__(
        self,
        *,
        inputs: Inputs,
        plan: Plan,
        driver: Driver,
        log: LogWriter,
        operator: Operator,
        display: Display,
        options: RunOptions,
        done: set[PointKey] | None = None,
        attempts: dict[PointKey, int] | None = None,
        gate: MoveGate | None = None,
        acquired: dict[PointKey, tuple[int, bool]] | None = None,
        steps: Sequence[StepKind] = STEP_KINDS,
        trajectories: dict[PointKey, Flown] | None = None,
    ) -> None:
        self.rig = inputs.rig
        self.plan = plan
        self.driver = driver
        self.log = log
        self.operator = operator
        self.display = display
        self.options = options
        self.gate = gate or MoveGate(self.rig)
        self.executor = Executor(
            driver, self.rig, log, options.sample_hz, options.stall_threshold_mm, display.sample
        )
        self.mover = GatedMover(rig=self.rig, executor=self.executor, gate=self.gate)
        self.ledger = Ledger(plan=plan, log=log, operator=operator, done=done, attempts=attempts)
        self.outcome = self.ledger.outcome
        self.recovery = RigRecovery(
            driver=driver,
            executor=self.executor,
            mover=self.mover,
            log=log,
            operator=operator,
            display=display,
        )
        self._planned = {p.point.key: p for p in plan.points}
        self.route = Route(legs=())
        self._left_move_s: list[float] = [0.0]  # move time from leg i of the route to its end
        self.progress = _Progress(total=len(self.ledger.pending))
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
                self.recovery.stop()
                self.outcome.aborted = True
                self.outcome.log_failed = exc
                self.outcome.reason = f"the log could not be written: {exc.cause.strerror or exc}"
        return self.outcome

    def _run(self, announce: Callable[[Session], None] | None) -> None:
        try:
            with waiting():  # a reset or homing may take long: Ctrl-C stops it at once
                self.recovery.prepare()
            self._skip_refused()
            self._reroute(again=self._resumed_attempt())
            self._refuse_unsafe_start()
            if announce is not None:
                announce(self)
            self._walk()
            checkpoint()  # a signal that came after the last move still ends the session
            self.log.event("finished", self.ledger.summary())
            self._ended("completed", "")
        except RouteRefused as exc:
            self.outcome.refused = True
            self._abort(str(exc))
        except Aborted as exc:
            if exc.park:
                self.recovery.park_after_abort(self.options.approach, self.progress.theta_deg)
            self._abort(str(exc))
        except DriverError as exc:  # outside a point: referencing, the reset of a fault
            self.recovery.stop()
            self._abort(f"CTS fault ({type(exc).__name__}): {exc}; resume with --resume")
        except (KeyboardInterrupt, AbortSignal):
            self.recovery.stop()
            self._abort(MACHINE.abort_reason("Ctrl-C: aborted by the operator"))
        except OSError as exc:  # the terminal or stdout is gone (EPIPE, EIO): nobody sees it
            self.recovery.stop()
            self._abort(f"the terminal or stdout was lost ({exc.strerror or exc}): aborted")

    def left_s(self) -> float:
        """Rig time still to come: every leg of the route from here, and every settle."""
        return self._left_move_s[0] + self.ledger.pending_settle_s

    def _abort(self, reason: str) -> None:
        MACHINE.aborting(reason)  # from here every signal is ignored: the log gets its end
        self.outcome.aborted = True
        self.outcome.reason = reason
        current = self.progress.current
        if current is not None and current.point.key not in self.ledger.done:
            answer = Answer(Decision.ABORTED, reason=reason)
            self.ledger.decide(current, self.progress.attempt, answer, None)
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
                    "not_done": str(len(self.ledger.pending)),
                },
            )
            self.log.flush(durable=True)

    # --- before any motion ------------------------------------------------------------

    def _skip_refused(self) -> None:
        """Points the plan refused (only with --skip-unsafe): logged as skipped, never moved to."""
        for p in self.plan.points:
            if not p.ok and p.point.key not in self.ledger.done:
                answer = Answer(Decision.SKIPPED, reason=f"refused by the plan: {p.reason}")
                self.ledger.decide(p, self.ledger.next_attempt(p), answer, None)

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
        pending = self.ledger.pending
        stops = Stops.build(
            keys=[p.point.key for p in pending],
            theta_deg=[p.point.theta_deg for p in pending],
            target_mm=[p.movers_mm for p in pending],
            allowed=[True] * len(pending),
            again=[again and k == 0 for k in range(len(pending))],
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
        pending = self.ledger.pending
        return bool(pending) and self.ledger.attempts.get(pending[0].point.key, 0) >= 1

    def _walk(self) -> None:
        """Execute the route leg by leg; re-route wherever the movers are not where it starts."""
        i = 0
        while True:
            refused = self._next_refused()
            if refused is not None:
                # A new route refused the next point: never skipped silently, the operator
                # is told why and decides (retry, skip, abort), as for any refused move.
                self._visit(refused)
                i = self._index_after(refused.point.key)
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
            i = self._index_after(planned.point.key)

    def _next_refused(self) -> PlannedPoint | None:
        """The next pending point, if the current route refuses it."""
        pending = self.ledger.pending
        if pending and pending[0].point.key in self.route.refused:
            return pending[0]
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
        key = planned.point.key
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
            self.mover.move(leg, at, Tally())
        except (DriverError, UnsafeMove) as exc:
            self.recovery.stop()
            self.log.event("fault", f"move to park: {exc}", "error")
            raise Aborted(
                f"could not reach the park position: {exc}; the movers are stopped"
            ) from None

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

    def _point(self, planned: PlannedPoint) -> None:
        self.progress.current = planned
        if planned.point.trajectory is not None:
            from campaign.runner.trajectory import Flight  # it is made of this session's pieces

            Flight(self, planned, self.trajectories.get(planned.point.key)).fly()
            self.progress.current = None
            self.progress.done += 1
            return
        while True:
            attempt = self.ledger.next_attempt(planned)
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
            failed = self.recovery.stop()
            if failed is None:
                self.log.event("interrupt", f"Ctrl-C at {where}: movers stopped", "warning")
                problem = "Interrupted: the movers are stopped (Ctrl-C again aborts)."
                return self._after_problem(planned, attempt, problem, tally)
            # The stop itself failed (a STOP answered STALE: the sequence is out of step):
            # say what it is, not that the movers were stopped by it.
            return self._fault(planned, attempt, failed, tally, "Interrupted; the stop failed: ")
        except UnsafeMove as exc:
            self.log.event("refused", f"{where}: move refused: {exc}", "error")
            problem = f"MOVE REFUSED: {exc}. Nothing moved."
            return self._after_problem(planned, attempt, problem, tally)
        except DriverError as exc:
            self.recovery.stop()
            return self._fault(planned, attempt, exc, tally)
        self.display.point_measured(result)
        ended = self.tunnel.at_point(result, "every-attempt").end  # before the operator decides
        if ended is not None:
            self.ledger.decide(planned, attempt, ended, result, tally)
            return ended
        if self.operator.interactive:
            self.log.flush()  # the samples are on disk before we wait for a person
        with waiting():
            answer = self.operator.review(result)
        if answer.decision is Decision.ACCEPTED:
            answer = self.tunnel.at_point(result, "accepted-only").end or answer
        if answer.decision is Decision.ACCEPTED and not result.in_tolerance:
            self.outcome.out_of_tolerance_accepted += 1
        self.ledger.decide(planned, attempt, answer, result, tally)
        return answer

    def _fault(
        self,
        planned: PlannedPoint,
        attempt: int,
        exc: DriverError,
        tally: Tally,
        before: str = "",
    ) -> Answer:
        """The driver failed at this point: log it, then ask, or abort when nothing more
        can be sent on the link."""
        where = f"{planned.point.run} point {planned.point.index}"
        kind = type(exc).__name__
        self.log.event("fault", f"{where}: {before}{kind}: {exc}", "error")
        problem = f"{before}FAULT ({kind}): {exc}. The movers are stopped."
        if isinstance(exc, _UNRECOVERABLE):
            # Nothing more can be sent on this link: no question, the campaign stops here.
            answer = Answer(
                Decision.ABORTED, reason=f"{problem} Resume the campaign with --resume."
            )
            self.display.message(answer.reason)
            self.ledger.decide(planned, attempt, answer, None, tally)
            return answer
        return self._after_problem(planned, attempt, problem, tally)

    def _after_problem(
        self, planned: PlannedPoint, attempt: int, problem: str, tally: Tally
    ) -> Answer:
        """Retry, skip or abort; retrying or going on first resets the CTS (and homes it)."""
        self.display.message(problem)
        self.display.message(self.recovery.where(planned.point.theta_deg))
        with waiting():
            choice = self.operator.recover(problem)
        if choice in (Recovery.ABORT, Recovery.ABORT_AND_PARK):
            park = choice is Recovery.ABORT_AND_PARK
            answer = Answer(Decision.ABORTED, reason=problem, park=park)
        elif failed := self.recovery.recover():
            answer = Answer(Decision.ABORTED, reason=f"{problem} {failed}")
        elif choice is Recovery.RETRY:
            answer = Answer(Decision.REPEATED, reason=f"retried after: {problem}")
        else:
            answer = Answer(Decision.SKIPPED, reason=problem)
        self.ledger.decide(planned, attempt, answer, None, tally)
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
            wall_time_s(
                self._left_move_s[first] + self.ledger.pending_settle_s, self.driver.time_base
            ),
        )
        for leg in legs:
            self.mover.move(leg, at, tally)
        return self.mover.measure(planned, attempt, tally, started)

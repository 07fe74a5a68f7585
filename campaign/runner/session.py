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
from typing import NoReturn

from campaign.interrupts import MACHINE, AbortSignal, checkpoint, shielded, waiting
from campaign.log import CONDITIONS, OUTCOME_METADATA, Flown, LogFailed, LogWriter
from campaign.output import estimate
from campaign.planning import (
    Approach,
    Estimate,
    Inputs,
    Leg,
    Plan,
    PlannedPoint,
    Route,
    Stops,
    estimate_time,
    plan_route,
)
from campaign.runner.display import Display
from campaign.runner.execute import Attempt, Executor, Tally
from campaign.runner.ledger import Ledger
from campaign.runner.ledger import Outcome as Outcome
from campaign.runner.measurement import PointResult
from campaign.runner.moving import GatedMover, UnsafeMove
from campaign.runner.operator import Answer, Control, Decision, Operator, Recovery, RunCommand
from campaign.runner.recovery import Aborted, RigRecovery
from campaign.steps import STEP_KINDS, SessionSteps, StepContext, StepKind, StepsDone
from cts_core.gate import MoveGate
from cts_core.uncertainty import Verdict
from drivers.base import Driver
from drivers.errors import NEEDS_RECONNECT, DriverError
from drivers.sim.probe import true_pose_probe
from schemas.expand import MatrixPoint, PointKey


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
    # The current attempt: its motion so far and, once settled, its measurement (an
    # abort at any moment keeps both in the point's decision).
    tally: Tally = field(default_factory=Tally)
    result: PointResult | None = None
    waived: tuple[str, ...] = ()  # kinds of step whose finding the operator accepted
    go_to: PlannedPoint | None = None  # the operator's next point, once this one is decided


class Session:
    """One session of a campaign: the plan's pending points walked along a route from
    where the movers are, each attempt moved, settled, measured, its steps run and its
    decision recorded; re-routed whenever the movers are not where the route goes on.

    `run()` is the whole session and returns its `Outcome`; `left_s()` the rig time
    still to come, `time_left()` everything still to come (the tunnel's time too). `done`
    and `attempts` come from the logs it resumes (every point decided for good, and the
    attempts so far at each), as does `acquired` (the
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
        self._unreadable = False  # the link is lost: where the rig is cannot be asked
        self._tunnel_at: MatrixPoint | None = None  # a point of the run the tunnel is set to
        self._stale = False  # the route was made for points the operator has since changed
        # The steps of each settled point: the tunnel's conditions, its data acquisition, ...
        context = StepContext(
            inputs.matrix.campaign,
            log,
            operator,
            display,
            acquired or {},
            sim_true_pose=true_pose_probe(driver),  # None but under --sim-truth
        )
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
            self._abort(str(exc), park=exc.park, note=exc.note)
        except DriverError as exc:  # outside a point: referencing, the reset of a fault
            self.recovery.stop()
            self._abort(f"CTS fault ({type(exc).__name__}): {exc}")
        except (KeyboardInterrupt, AbortSignal):
            self.recovery.stop()
            signal_name = MACHINE.abort_reason("Ctrl-C")
            by = f" by {self.operator.name}" if "Ctrl-C" in signal_name else ""
            self._abort(f"{signal_name}: aborted{by}")
        except OSError as exc:  # the terminal or stdout is gone (EPIPE, EIO): nobody sees it
            self.recovery.stop()
            self._abort(f"the terminal or stdout was lost ({exc.strerror or exc}): aborted")

    def left_s(self) -> float:
        """Rig time still to come: every leg of the route from here, and every settle."""
        return self._left_move_s[0] + self.ledger.pending_settle_s

    def time_left(self, first: int = 0) -> Estimate:
        """Everything still to come from leg `first` of the route: its legs, the settling
        of every point to do, and the tunnel's own time (its changes of conditions and sting
        tip, the acquisitions: campaign.planning.estimate_time, as cts plan counts them)."""
        points = [p.point for p in self.ledger.pending]
        legs = self.route.legs[first:]
        flown = {key: len(f.steps) for key, f in self.trajectories.items()}
        return estimate_time(legs, points, self.plan.tunnel_times, self._tunnel_at, flown)

    def _abort(self, cause: str, park: bool = False, note: str = "") -> None:
        """The session ends here: `cause` says what happened and who decided. The current
        point's decision (with what it measured) is on disk before the move to park, if the
        operator chose park; the reason then says where the rig was left."""
        MACHINE.aborting(cause)  # from here every signal is ignored: the log gets its end
        cause = self._placed(cause)
        current = self.progress.current
        if current is not None and current.point.key not in self.ledger.done:
            going = (
                "the rig goes to park (a checked move)" if park else f"the rig stays {self._at()}"
            )
            answer = Answer(Decision.ABORTED, note, f"{cause}; {going}")
            p = self.progress
            self.ledger.decide(current, p.attempt, answer, p.result, p.tally)
        mounted = self.progress.theta_deg  # park is checked at the sting tip on the rig
        refused = self.recovery.park_after_abort(self.options.approach, mounted) if park else "-"
        left = "the rig parked" if not refused else f"the rig stayed {self._at()}"
        if park and refused:
            left = f"{refused}: {left}"
        reason = f"{cause}; {left}"
        self.outcome.aborted = True
        self.outcome.reason = reason
        self.log.event("aborted", reason, "error")
        self._ended("aborted", reason)

    def _theta(self) -> float:
        """The sting tip on the rig now (the point's, before its run is set; 0 at first)."""
        if self.progress.theta_deg is not None:
            return self.progress.theta_deg
        current = self.progress.current
        return current.point.theta_deg if current is not None else 0.0

    def link_lost(self) -> None:
        """Nothing more can be sent or read on the link: where the rig is goes unasked."""
        self._unreadable = True

    def abort_unrecoverable(self, problem: str, fault: str) -> NoReturn:
        """Nothing more can be sent on this link (a fault of `drivers.errors.NEEDS_RECONNECT`): no
        question, the campaign stops here; `problem` to the operator, `fault` the reason."""
        self.link_lost()
        self.display.message(f"{problem} Resume the campaign with --resume.")
        why = "nothing more can be sent (resume the campaign with --resume)"
        raise Aborted(f"{fault}; {why}") from None

    def _at(self) -> str:
        """`at x 10.000 y -5.000 mm alpha 0.000 deg` (the potentiometers'), for the log."""
        if self._unreadable:
            return "where the link was lost (the movers e-stopped; the pose cannot be read)"
        return f"at {self.recovery.pose(self._theta())}"

    def _placed(self, cause: str) -> str:
        """The cause with the point it happened at, where it does not say it already."""
        current = self.progress.current
        if current is not None:
            place = f"{current.point.run} point {current.point.index}"
        elif self.progress.run is not None:
            place = f"run {self.progress.run}"
        else:
            return cause
        return cause if place in cause else f"{cause} at {place}"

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
                    "retried": str(o.retried),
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
            via_mm=[p.waypoints_mm for p in pending],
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
            if self._stale:  # what is left to do changed (skipped ahead, gone to a point)
                self._stale = False
                self._reroute(again=self._resumed_attempt())
                i = 0
            if i >= len(self.route.legs):
                return
            leg = self.route.legs[i]
            # The movers are not where the leg starts, or the leg serves a point that is
            # not the next to do.
            pending = self.ledger.pending
            elsewhere = leg.point is not None and (not pending or leg.point != pending[0].point.key)
            if leg.start_steps != self.executor.position_steps() or elsewhere:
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
        self.display.message(f"Moving to the park position {what}; the moves left take {left}.")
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
        self._tunnel_at = p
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
            if answer.decision is not Decision.REPEATED:
                break
        self.progress.current = None
        self.progress.done += 1
        target, self.progress.go_to = self.progress.go_to, None
        if target is not None and target in self.ledger.pending:
            self.ledger.to_front(target)
            self._stale = True  # the walk re-routes to it

    def _attempt(self, planned: PlannedPoint, attempt: int) -> Answer:
        """Move, measure, ask; on a fault or Ctrl-C stop first, then ask what to do."""
        where = f"{planned.point.run} point {planned.point.index}"
        tally = Tally()
        self.progress.tally, self.progress.result, self.progress.waived = tally, None, ()
        try:
            result = self._measure(planned, attempt, tally)
        except KeyboardInterrupt:
            MACHINE.interrupted()  # from here a second Ctrl-C aborts
            failed = self.recovery.stop()
            if failed is not None:
                # The stop itself failed (a STOP answered STALE: the sequence is out of step):
                # say what it is, not that the movers were stopped by it.
                return self._fault(
                    planned, attempt, failed, tally, "Interrupted; the stop failed: "
                )
            self.log.event("interrupt", f"Ctrl-C at {where}: movers stopped", "warning")
            problem = "Interrupted: the movers are stopped (Ctrl-C again aborts)."
            by = f"Ctrl-C by {self.operator.name}"
            cause = f"{by} {self._during()} {where}: the movers stopped {self._at()}"
            return self._after_problem(planned, attempt, problem, cause, tally)
        except UnsafeMove as exc:
            self.log.event("refused", f"{where}: move refused: {exc}", "error")
            problem = f"MOVE REFUSED: {exc}. Nothing moved."
            cause = (
                f"the move to {where} was refused ({exc}): nothing moved, the rig is {self._at()}"
            )
            return self._after_problem(planned, attempt, problem, cause, tally)
        except DriverError as exc:
            self.recovery.stop()
            return self._fault(planned, attempt, exc, tally)
        self.progress.result = result
        self.display.point_measured(result)
        self._control(self.operator.poll(), planned)  # a command typed while it settled
        done = self.steps_at(result, "every-attempt")  # before the operator decides
        if done.end is not None:
            return self._decided(planned, attempt, done.end, result, tally)
        if self.operator.interactive:
            self.log.flush()  # the samples are on disk before we wait for a person
        answer = self._review(planned, result)
        if answer.decision is Decision.ACCEPTED:
            answer = self.steps_at(result, "accepted-only").end or answer
        return self._decided(planned, attempt, answer, result, tally)

    def _during(self) -> str:
        """`during the point leg to` or `while settling at`, for a cause."""
        motion = self.executor.motion
        if motion is None:
            return "at"
        if motion.what == "settle":
            return "while settling at"
        return f"during the {motion.what} leg to"

    def steps_at(self, result: PointResult, when: str) -> StepsDone:
        """The point's steps that run `when`, counted: their failed runs, what was waived
        (a captive trajectory's rig poses run theirs through it too)."""
        done = self.tunnel.at_point(result, when)
        o = self.outcome
        for r in done.results:
            o.step_failed[r.kind] = o.step_failed.get(r.kind, 0) + r.failed
            o.step_waived.setdefault(r.kind, 0)
            if r.waived:
                self.progress.waived += (r.kind,)
        return done

    def _decided(
        self,
        planned: PlannedPoint,
        attempt: int,
        answer: Answer,
        result: PointResult,
        tally: Tally,
    ) -> Answer:
        """The answer recorded (an abort is recorded by the session's end, `_abort`)."""
        if answer.decision is Decision.ABORTED:
            raise Aborted(
                answer.reason or f"aborted by {self.operator.name}", answer.park, answer.note
            )
        if answer.decision is Decision.ACCEPTED:
            if result.verdict is Verdict.OUT:
                self.outcome.out_of_tolerance_accepted += 1
            elif result.verdict is Verdict.UNDECIDED:
                self.outcome.undecided_accepted += 1
            for kind in self.progress.waived:
                self.outcome.step_waived[kind] = self.outcome.step_waived.get(kind, 0) + 1
        self.ledger.decide(planned, attempt, answer, result, tally)
        return answer

    def _review(self, planned: PlannedPoint, result: PointResult) -> Answer:
        """The operator's decision; a run-control command is carried out, then asked again."""
        while True:
            with waiting():
                answer = self.operator.review(result)
            if isinstance(answer, Answer):
                return answer
            self._control(answer, planned)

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
        fault = f"{before}FAULT ({kind}) {self._during()} {where}: {exc}"
        if isinstance(exc, NEEDS_RECONNECT):
            self.abort_unrecoverable(problem, fault)
        cause = f"{fault}; the movers stopped {self._at()}"
        return self._after_problem(planned, attempt, problem, cause, tally)

    def _after_problem(
        self, planned: PlannedPoint, attempt: int, problem: str, cause: str, tally: Tally
    ) -> Answer:
        """Retry, skip or abort; retrying or going on first resets the CTS (and homes it).
        `problem` is what the operator reads, `cause` what the log keeps: what happened, who
        did it, and where the rig is."""
        self.display.message(problem)
        self.display.message(self.recovery.where(planned.point.theta_deg))
        with waiting():
            choice = self.operator.recover(problem)
        who = self.operator.name
        if choice in (Recovery.ABORT, Recovery.ABORT_AND_PARK):
            raise Aborted(f"{cause}; aborted by {who}", park=choice is Recovery.ABORT_AND_PARK)
        if failed := self.recovery.recover():  # a sentence: "The CTS could not be reset."
            raise Aborted(f"{cause}; {failed[:1].lower()}{failed[1:].rstrip('.')}")
        if choice is Recovery.RETRY:
            answer = Answer(Decision.REPEATED, reason=f"retried after: {cause}", retry=True)
        else:
            answer = Answer(Decision.SKIPPED, reason=f"{cause}; skipped by {who}")
        self.ledger.decide(planned, attempt, answer, None, tally)
        MACHINE.handled()  # the operator answered: the next Ctrl-C is a first one
        return answer

    def _measure(self, planned: PlannedPoint, attempt: int, tally: Tally) -> PointResult:
        p = planned.point
        at = Attempt(p.run, p.index, attempt, p.theta_deg, planned.movers_mm)
        started = time.monotonic()
        legs, first = self._legs_for(planned, attempt)
        self.display.point_started(
            planned,
            attempt,
            self.progress.done + 1,
            self.progress.total,
            self.time_left(first),
        )
        for leg in legs:
            self.mover.move(leg, at, tally)
        return self.mover.measure(planned, attempt, tally, started)

    # --- run control: pause, skip ahead, go to a point ---------------------------------

    def _control(self, command: RunCommand | None, planned: PlannedPoint) -> None:
        """A command the operator typed at the decision prompt or while the point settled."""
        if command is None:
            return
        if command.control is Control.PAUSE:
            self._pause(planned)
        elif command.control is Control.SKIP_AHEAD:
            self._skip_ahead(planned, command.reason)
        elif command.target is not None:
            self._go_to(planned, command.target)

    def _pause(self, planned: PlannedPoint) -> None:
        """The rig holds at the point (nothing is sent) until the operator goes on."""
        where = f"{planned.point.run} point {planned.point.index}"
        held = f"the rig holds {self._at()}"
        self.log.event("pause", f"paused by {self.operator.name} at {where}: {held}")
        self.display.message(f"Paused at {where}: {held}.")
        with waiting():
            answer = self.operator.paused(f"Paused at {where}.")
        if answer is not None:
            raise Aborted(answer.reason, park=answer.park)
        self.log.event("resume", f"{self.operator.name} went on at {where}")

    def _upcoming(self, current: PlannedPoint) -> PlannedPoint | None:
        """The point the walk goes to once the current one is decided."""
        if self.progress.go_to is not None:
            return self.progress.go_to
        return next((p for p in self.ledger.pending if p is not current), None)

    def _skip_ahead(self, current: PlannedPoint, reason: str) -> None:
        """The next point is skipped before anything moves to it (logged, with the reason)."""
        skipped = self._upcoming(current)
        if skipped is None:
            self.display.message("  No point is left after this one to skip.")
            return
        here = f"{current.point.run} point {current.point.index}"
        there = f"{skipped.point.run} point {skipped.point.index}"
        why = reason or f"skipped ahead by {self.operator.name}"
        answer = Answer(Decision.SKIPPED, reason=f"{why} (at {here}, before it was moved to)")
        self.ledger.decide(skipped, self.ledger.next_attempt(skipped), answer, None)
        self.progress.done += 1
        self._stale = True
        if self.progress.go_to is skipped:
            self.progress.go_to = None
        self.display.message(f"  -> skipped {there} ahead: it will not be moved to")

    def _go_to(self, current: PlannedPoint, key: PointKey) -> None:
        """The next point is this one, once the current one is decided; the points it
        jumps over stay to do, right after it. Its legs are checked as every leg is."""
        target = self._planned.get(key)
        there = f"{key[0]} point {key[1]}"
        if target is None:
            self.display.message(f"  There is no {there} in this campaign.")
            return
        if target is current or not target.ok:
            why = "it is the point here" if target is current else f"refused: {target.reason}"
            self.display.message(f"  Not going to {there}: {why}.")
            return
        if key in self.ledger.done:
            self.ledger.reopen(target)  # measured again: the last accepted decision counts
            self.progress.total += 1
        self.progress.go_to = target
        here = f"{current.point.run} point {current.point.index}"
        self.log.event("go-to", f"{self.operator.name} at {here}: {there} next")
        self.display.message(f"  -> next: {there}, once {here} is decided (its legs checked)")

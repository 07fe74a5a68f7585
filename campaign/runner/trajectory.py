"""A captive trajectory flown on the rig, one rig pose at a time (docs/trajectory.md).

At each pose the integrator needs the loads at (`cts_core.trajectory.Stepper`):
1. the pose in the model frame, its movers through the inverse kinematics and
   the workspace limits, and the legs from where the movers are (the route's own
   function, every leg asked of the session's gate) with their clearance against
   the rig's margin and the trajectory's; anything refused ends the trajectory at
   the last pose measured, with the reason, and nothing moves;
2. the legs moved (each checked by the gate once more from the real step
   counts), the model settled and its pose measured, as at every point;
3. the point's steps (`campaign.steps.SessionSteps`): the `conditions` step's
   Mach number and pressure give the tunnel's dynamic pressure, the `acquire`
   step's values the balance's loads, reduced to coefficients;
4. the coefficients taken by the stepper: the forces by origin, one more stage or
   step integrated; the record of it all (`/cts/trajectory`) written durably,
   with the next pose, before anything moves again; its dot on the Foxglove path.

The operator flies it continuously (a Ctrl-C stops the movers and asks) or step
by step (a confirmation at each pose); `--yes` flies it continuously. A
trajectory resumes from its log: the coefficients it took, replayed, give back
its state bit for bit, and it flies on from the pose it needed next.

Each rig pose is an attempt at the trajectory's point (attempt = its number + 1),
so its samples, legs and acquisitions are told apart in the log; the point's one
`/cts/point` decision, when the trajectory ends, is `accepted` with the reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any, TypeVar

from campaign.decisions import Answer, Decision, Recovery
from campaign.interrupts import MACHINE, waiting
from campaign.log import MARKERS, TRAJECTORY, Flown, Synced, trajectory_marker
from campaign.planning import Leg, PlannedPoint, Stops, plan_route
from campaign.runner.execute import Attempt, Tally
from campaign.runner.measurement import PointResult, uncertainty_json, verdict_json
from campaign.runner.moving import UnsafeMove
from campaign.runner.operator import Flying
from campaign.runner.recovery import Aborted
from campaign.steps import StepsDone
from cts_core.errors import CtsCoreError, LimitError
from cts_core.limits import headroom_mm
from cts_core.rig import solve_pose
from cts_core.scene import scene_for
from cts_core.trajectory import (
    Coefficients,
    Evaluation,
    Loads,
    Taken,
    coefficients,
    incidence_rad,
    read_loads,
)
from cts_core.uncertainty import COVERAGE_K, Verdict
from drivers.errors import NEEDS_RECONNECT, DriverError
from schemas.trajectory_setup import Trajectory

if TYPE_CHECKING:
    from campaign.runner.session import Session

_A = TypeVar("_A")


class Flight:
    """One trajectory of a session, from its first pose (or the one its log needs next)
    to its end."""

    def __init__(self, session: Session, planned: PlannedPoint, flown: Flown | None) -> None:
        trajectory = planned.point.trajectory
        if trajectory is None:
            raise ValueError(f"{planned.point.run} point {planned.point.index}: no trajectory")
        self.session = session
        self.planned = planned
        self.trajectory: Trajectory = trajectory
        self.stepper = trajectory.stepper()
        self.flown = flown or Flown()
        self.mode = Flying.CONTINUOUS
        self.last: tuple[PlannedPoint, PointResult] | None = None
        self.path_mm: tuple[float, float] | None = None  # the last measured P_M, for Foxglove
        self.again = False  # the next legs back every mover off first (after a stop)
        self.tally = Tally()  # every leg of it: the point's move_s and wall_s when it ends
        self._syncing: Synced | None = None  # the last pose's record, on its way to disk

    # --- the whole trajectory ---------------------------------------------------------

    def fly(self) -> None:
        """Fly it to its end; raises session.Aborted when the operator aborts (the log keeps
        every pose flown, so that a resume flies on from the next)."""
        s, p = self.session, self.planned.point
        self._replay()
        s.display.message(f"Run {p.run}: {self.trajectory.describe()}.")
        if self.flown.steps and not self.stepper.ended:
            last = self.stepper.last
            s.display.message(
                f"  Resumed from the log: {len(self.flown.steps)} rig poses flown, step "
                f"{len(self.stepper.states) - 1} at t = {last.t_s:.4f} s; on from the next pose."
            )
        s.progress.waived = ()  # the kinds of step waived at any rig pose: counted at its end
        try:
            if not self.stepper.ended:
                self._start()
            while not self.stepper.ended:
                self._pose()
            self._finish(self.stepper.ended)
        finally:
            self._synced()

    def _synced(self) -> None:
        """The last pose's record on disk: before any move, any question, the end."""
        if self._syncing is not None:
            syncing, self._syncing = self._syncing, None
            syncing.wait()

    def _ask(self, question: Callable[[], _A]) -> _A:
        """A question to the operator, the records on disk first (a person may take long);
        a Ctrl-C while it waits aborts (campaign.interrupts)."""
        self._synced()
        if self.session.operator.interactive:
            self.session.log.flush()
        with waiting():
            return question()

    def _start(self) -> None:
        choice = self._ask(lambda: self.session.operator.fly("start"))
        self._follow(choice, "", f"before the trajectory of {self._where()} began")
        self.mode = choice

    def _where(self) -> str:
        """`T1 point 1` (the trajectory's point, as the session's abort names it)."""
        p = self.planned.point
        return f"{p.run} point {p.index}"

    def _replay(self) -> None:
        """The state the log holds: its poses' coefficients taken again, each one's state
        checked against the logged one (bit for bit)."""
        for record in self.flown.steps:
            evaluation = self.stepper.pending
            logged = record["state"]
            if evaluation.number != record["evaluation"] or evaluation.state.as_json() != logged:
                raise Aborted(
                    f"the logged trajectory of run {self.planned.point.run} does not replay: rig "
                    f"pose {record['evaluation']} was at t = {logged['t_s']:g} s, z = "
                    f"{logged['z_m']:g} m in the log, {evaluation.state.z_m:g} m now (the "
                    "matrix changed?); nothing moved"
                )
            c = record["coefficients"]
            self.stepper.take(Coefficients(float(c["cn"]), float(c["ca"]), float(c["cm"])))
            measured = record.get("measured")
            if isinstance(measured, dict) and all(
                isinstance(measured.get(k), int | float) for k in ("x_mm", "y_mm")
            ):
                self.path_mm = (float(measured["x_mm"]), float(measured["y_mm"]))
        if self.flown.ended and not self.stepper.ended:
            self.stepper.stop(self.flown.ended)

    # --- one rig pose -----------------------------------------------------------------

    def _pose(self) -> None:
        s = self.session
        evaluation = self.stepper.pending
        attempt = evaluation.number + 1
        s.progress.attempt = attempt
        s.progress.tally, s.progress.result = self.tally, None
        s.ledger.attempts[self.planned.point.key] = attempt
        target = self._target(evaluation)
        if target is None:
            return
        legs = self._legs(evaluation, target)
        if legs is None:
            return
        try:
            result = self._measure(target, legs, attempt)
        except KeyboardInterrupt:
            self._interrupted()
            return
        except DriverError as exc:
            self._fault(exc)
            return
        except UnsafeMove as exc:
            self.stepper.stop(f"the gate refused the leg to the next pose: {exc}")
            return
        s.progress.result = result  # an abort's decision keeps what the pose measured
        done = s.steps_at(result, "every-attempt")
        if done.end is not None:
            self._ended_by(done.end)
            return
        tunnel = self._tunnel(result, done)
        try:
            loads = read_loads(self.trajectory.balance, done.values("acquire"))
            taken_c = coefficients(
                loads,
                tunnel["dynamic_pressure_pa"],
                self.trajectory.model.store,
                self.trajectory.model.scale,
            )
        except CtsCoreError as exc:
            self._balance_failed(str(exc))
            return
        taken = self.stepper.take(taken_c)
        self._record(evaluation, result, done, tunnel, loads, taken)
        self.last = (target, result)
        self.again = False
        if self.mode is Flying.STEP and not self.stepper.ended:
            self._ask_step()

    def _target(self, evaluation: Evaluation) -> PlannedPoint | None:
        """The planned point of this pose (its movers and step counts), or None when the
        pose is outside the workspace or within the margin of a limit (then it ends)."""
        rig, p, pose = self.session.rig, self.planned.point, evaluation.pose
        try:
            movers, steps = solve_pose(rig, pose.x_mm, pose.y_mm, pose.alpha_deg, p.theta_deg)
        except LimitError as exc:
            self.stepper.stop(f"the next pose is outside the workspace: {exc.reason}")
            return None
        mm = (float(movers.dx_mm), float(movers.dyf_mm), float(movers.dym_mm))
        margin = self.trajectory.ends.margin_mm
        room, limit = headroom_mm(rig.workspace, *mm)
        if evaluation.number > 0 and margin > 0 and room < margin:
            self.stepper.stop(
                f"the workspace: the next pose is {room:.2f} mm from {limit}, within the "
                f"trajectory's margin of {margin:g} mm"
            )
            return None
        point = replace(p, x_mm=pose.x_mm, y_mm=pose.y_mm, alpha_deg=pose.alpha_deg)
        whole = (int(steps.dx_steps), int(steps.dyf_steps), int(steps.dym_steps))
        return replace(self.planned, point=point, movers_mm=mm, steps=whole)

    def _legs(self, evaluation: Evaluation, target: PlannedPoint) -> tuple[Leg, ...] | None:
        """The legs from where the movers are to this pose, every one checked; None when
        the route refuses one, or one comes within the margin (then it ends)."""
        s, key = self.session, self.planned.point.key
        theta = target.point.theta_deg
        stops = Stops.build([key], [theta], [target.movers_mm], [True], [self.again])
        route = plan_route(
            stops,
            s.rig,
            s.options.approach,
            s.executor.position_steps(),
            s.progress.theta_deg,
            s.gate,
            end_at_park=False,
        )
        refusal = route.refused.get(key)
        legs = route.by_point.get(key, ())
        if refusal is not None or not legs:
            why = refusal.reason if refusal is not None else "no route to it"
            self.stepper.stop(f"the envelope: the gate refused the leg to the next pose: {why}")
            return None
        margin = self.trajectory.ends.margin_mm
        if evaluation.number > 0 and margin > 0 and legs:
            nearest = min(legs, key=lambda leg: leg.min_clearance_mm)
            limit = scene_for(s.rig).margin_mm + margin  # the scene is built once a rig
            if nearest.min_clearance_mm < limit:
                where = nearest.check.nearest if nearest.check is not None else ""
                self.stepper.stop(
                    f"the envelope: the {nearest.purpose} leg to the next pose comes within "
                    f"{nearest.min_clearance_mm:.2f} mm ({where}), inside the rig's margin "
                    f"and the trajectory's ({limit:g} mm)"
                )
                return None
        return legs

    def _measure(self, target: PlannedPoint, legs: tuple[Leg, ...], attempt: int) -> PointResult:
        s, p = self.session, target.point
        at = Attempt(p.run, p.index, attempt, p.theta_deg, target.movers_mm)
        tally = Tally()
        started = time.monotonic()
        self._synced()  # nothing moves past a record that is not on disk
        try:
            for leg in legs:
                s.mover.move(leg, at, tally)
            return s.mover.measure(target, attempt, tally, started)
        finally:
            self.tally.move_s += tally.move_s
            self.tally.wall_s += time.monotonic() - started

    def _tunnel(self, result: PointResult, done: StepsDone) -> dict[str, Any]:
        """The tunnel's Mach number and pressure (the conditions step's, else the run's)
        and its dynamic pressure."""
        p = result.planned.point
        read = done.values("conditions")
        measured = "mach" in read and "pressure_bar" in read
        mach = float(read["mach"]) if measured else p.mach
        pressure = float(read["pressure_bar"]) if measured else p.pressure_bar
        return {
            "mach": mach,
            "pressure_bar": pressure,
            "dynamic_pressure_pa": self.trajectory.tunnel_q_pa(mach, pressure),
            "source": "measured" if measured else "requested",
        }

    def _record(
        self,
        evaluation: Evaluation,
        result: PointResult,
        done: StepsDone,
        tunnel: dict[str, Any],
        loads: Loads,
        taken: Taken,
    ) -> None:
        """The pose's record, durable before anything moves again, and its dot on the path."""
        s, p, t = self.session, self.planned.point, self.trajectory
        nxt = None if self.stepper.ended else self.stepper.pending
        error = result.error
        # Out to the OS now, on disk before the next move (its fsync overlaps the next
        # pose's checks: Flight._synced).
        self._syncing = s.log.write_syncing(
            TRAJECTORY,
            {
                "kind": "step",
                "run": p.run,
                "index": p.index,
                "attempt": result.attempt,
                "evaluation": evaluation.number,
                "step": evaluation.step,
                "stage": evaluation.stage,
                "method": t.method.name,
                "dt_s": t.dt_s,
                "state": evaluation.state.as_json(),
                "incidence_deg": math.degrees(incidence_rad(t.model, evaluation.state)),
                "commanded": _finite(result.commanded.as_json()),
                "measured": None if result.measured is None else result.measured.as_json(),
                "error": None if error is None else error.as_json(),
                "in_tolerance": verdict_json(result),  # as at every point (the decision rule)
                "uncertainty": uncertainty_json(result),  # of `measured`
                "tunnel": tunnel,
                "values": dict(done.values("acquire")),
                "loads": loads.as_json(),
                "coefficients": taken.coefficients.as_json(),
                "forces": taken.forces.as_json(),
                "derivative": list(taken.derivative),
                "completed": None if taken.completed is None else taken.completed.as_json(),
                "next": None
                if nxt is None
                else {
                    "evaluation": nxt.number,
                    "step": nxt.step,
                    "stage": nxt.stage,
                    "state": nxt.state.as_json(),
                    "pose": nxt.pose.as_json(),
                },
                "ended": taken.ended,
            },
        )
        if result.measured is not None:
            here = (result.measured.x_mm, result.measured.y_mm)
            marker = trajectory_marker(
                p.run, p.index, evaluation.number, here, self.path_mm, time.time_ns()
            )
            s.log.write(MARKERS, marker)
            self.path_mm = here
        s.display.message(_pose_line(evaluation, result, taken))

    # --- the operator, and what ends it -------------------------------------------------

    def _ask_step(self) -> None:
        choice = self._ask(lambda: self.session.operator.fly("step"))
        name = self.session.operator.name
        self._follow(choice, f"stopped by {name}", f"at rig pose {self._pose_number()}")

    def _pose_number(self) -> int:
        return self.stepper.evaluations - 1 if self.stepper.ended else self.stepper.pending.number

    def _follow(self, choice: Flying, stopped: str, when: str) -> None:
        """The operator's answer carried out; an abort names who and when (the session's
        abort adds where the rig was left, parked or where it stands)."""
        if choice in (Flying.ABORT, Flying.ABORT_AND_PARK):
            name = self.session.operator.name
            raise Aborted(
                f"the trajectory of {self._where()} aborted by {name} {when}",
                park=choice is Flying.ABORT_AND_PARK,
            )
        if choice is Flying.STOP:
            self.stepper.stop(stopped)
        else:
            self.mode = choice

    def _interrupted(self) -> None:
        """Ctrl-C: the movers are stopped first, then the operator says how to go on; the
        pose is flown again from where the movers stopped, along newly checked legs."""
        s = self.session
        MACHINE.interrupted()  # from here a second Ctrl-C aborts
        failed = s.recovery.stop()
        self._synced()
        if failed is not None:  # the stop itself failed: a fault, said as one
            self._fault(failed, "Interrupted; the stop failed: ")
            return
        pose = self.stepper.pending.number
        where = f"{self.planned.point.run} trajectory, rig pose {pose}"
        s.log.event("interrupt", f"Ctrl-C at {where}: movers stopped", "warning")
        s.display.message("Interrupted: the movers are stopped (Ctrl-C again aborts).")
        s.display.message(s.recovery.where(self.planned.point.theta_deg))
        choice = self._ask(lambda: s.operator.fly("interrupted"))
        stopped = f"stopped by {s.operator.name} after a Ctrl-C"
        self._follow(choice, stopped, f"after a Ctrl-C at rig pose {pose}")
        MACHINE.handled()
        self.again = True

    def _fault(self, exc: DriverError, before: str = "") -> None:
        s = self.session
        if not before:
            s.recovery.stop()
        self._synced()
        kind = type(exc).__name__
        pose = self.stepper.pending.number
        where = f"{self.planned.point.run} trajectory, rig pose {pose}"
        s.log.event("fault", f"{where}: {before}{kind}: {exc}", "error")
        problem = f"{before}FAULT ({kind}): {exc}. The movers are stopped."
        fault = f"{before}FAULT ({kind}) at rig pose {pose} of the trajectory of {self._where()}"
        if isinstance(exc, NEEDS_RECONNECT):
            s.abort_unrecoverable(problem, f"{fault}: {exc}")
        s.display.message(problem)
        s.display.message(s.recovery.where(self.planned.point.theta_deg))
        recovery = self._ask(lambda: s.operator.recover(problem))
        if recovery in (Recovery.ABORT, Recovery.ABORT_AND_PARK):
            raise Aborted(
                f"{fault}: {exc}; aborted by {s.operator.name}",
                park=recovery is Recovery.ABORT_AND_PARK,
            )
        failed = s.recovery.recover()
        if failed:
            raise Aborted(f"{fault}: {exc}; {failed[:1].lower()}{failed[1:].rstrip('.')}")
        MACHINE.handled()
        if recovery is Recovery.SKIP:
            self.stepper.stop(f"stopped by {s.operator.name} after a fault: {kind}: {exc}")
        self.again = True

    def _balance_failed(self, problem: str) -> None:
        s = self.session
        text = f"BALANCE READING FAILED: {problem}"
        s.display.message(text)
        recovery = self._ask(lambda: s.operator.step_failed(text))
        if recovery is Recovery.RETRY:
            MACHINE.handled()
            return
        by = s.operator.name
        if recovery is Recovery.SKIP:
            self._ended_by(Answer(Decision.SKIPPED, reason=f"{text}; skipped by {by}"))
            return
        park = recovery is Recovery.ABORT_AND_PARK
        self._ended_by(Answer(Decision.ABORTED, reason=f"{text}; aborted by {by}", park=park))

    def _ended_by(self, answer: Answer) -> None:
        """A step (or the balance) ended the pose: skipped ends the trajectory, aborted the
        campaign."""
        by = self.session.operator.name
        if answer.decision is Decision.ABORTED:
            raise Aborted(answer.reason or f"aborted by {by}", park=answer.park)
        self.stepper.stop(answer.reason or f"stopped by {by}")

    def _finish(self, reason: str) -> None:
        """The end record, durable, then the point's decision (accepted, with the reason)."""
        s, p = self.session, self.planned.point
        last = self.stepper.last
        self._synced()
        s.log.write_durable(
            TRAJECTORY,
            {
                "kind": "end",
                "run": p.run,
                "index": p.index,
                "reason": reason,
                "evaluations": self.stepper.evaluations,
                "last": last.as_json(),
            },
        )
        s.display.message(
            f"Trajectory of run {p.run} ended: {reason}; {len(self.stepper.states) - 1} steps, "
            f"{self.stepper.evaluations} rig poses, t = {last.t_s:.4f} s, x {last.x_m:+.3f} m, "
            f"z {last.z_m:+.3f} m, pitch {last.theta_deg:+.2f} deg."
        )
        planned, result = self.last if self.last is not None else (self.planned, None)
        attempt = max(1, self.stepper.evaluations)
        answer = Answer(Decision.ACCEPTED, reason=f"trajectory ended: {reason}")
        for kind in dict.fromkeys(s.progress.waived):
            s.outcome.step_waived[kind] = s.outcome.step_waived.get(kind, 0) + 1
        s.ledger.decide(planned, attempt, answer, result, self.tally)


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: v if math.isfinite(v) else None for k, v in values.items()}


def stage_text(evaluation: Evaluation) -> str:
    """`step 8` for a step's first evaluation, `step 8, stage 3` for a later stage (a
    `step 8.3` read as a decimal)."""
    if evaluation.stage == 0:
        return f"step {evaluation.step}"
    return f"step {evaluation.step}, stage {evaluation.stage + 1}"


def _pose_line(evaluation: Evaluation, result: PointResult, taken: Taken) -> str:
    """One line per rig pose: the state, the pose and its error, the coefficients."""
    state, c = evaluation.state, taken.coefficients
    error = result.error
    err = "not measured" if error is None else f"error {math.hypot(error.x_mm, error.y_mm):.4f}"
    if error is not None:
        u = result.uncertainty  # expanded (k = 2), as the verdict reads it
        err += " mm" if u is None else f" ± {COVERAGE_K * u.position_mm:.4f} mm"
        if result.verdict is not Verdict.IN:
            err += f", {result.verdict.value}"  # out of tolerance, or undecided
    pose = result.commanded
    return (
        f"  {stage_text(evaluation)} (rig pose {evaluation.number}): t "
        f"{state.t_s:.4f} s, x {state.x_m:+.3f} "
        f"z {state.z_m:+.3f} m, pitch {state.theta_deg:+.2f} deg; pose x {pose.x_mm:.2f} "
        f"y {pose.y_mm:.2f} mm alpha {pose.alpha_deg:.2f} deg ({err}); C_N {c.cn:+.4f} "
        f"C_A {c.ca:+.4f} C_m {c.cm:+.4f}"
    )

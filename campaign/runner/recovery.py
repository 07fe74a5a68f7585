"""Stopping the rig and bringing it back: after a stop, a fault, a Ctrl-C, an abort.

The movers are stopped first (a controlled stop, else the e-stop), and no signal
cuts that short. A fault or an e-stop is reset, and the movers are referenced
again, only on the operator's deliberate word (`reset`, `home`), logged first with
who decided it; under --yes only on a simulator. After an abort the operator may
choose to end at park: one checked route from where the movers are, no point on
it; a refusal or a fault leaves them where they are.
"""

from __future__ import annotations

from campaign.decisions import Aborted as Aborted
from campaign.decisions import PromptAborted
from campaign.interrupts import AbortSignal, shielded, waiting
from campaign.log import LogWriter
from campaign.planning import Approach, Stops, plan_route
from campaign.runner.display import Display
from campaign.runner.execute import Attempt, Executor, Tally
from campaign.runner.moving import GatedMover, UnsafeMove
from campaign.runner.operator import Action, Operator
from campaign.runner.progress import pose_text
from drivers.base import Driver
from drivers.errors import DriverError
from drivers.status import State, Status, steps_tuple
from drivers.timeouts import HOME_TIMEOUT_S


class RigRecovery:
    """Stops, resets and homing of one session's rig, each on the operator's word."""

    def __init__(
        self,
        *,
        driver: Driver,
        executor: Executor,
        mover: GatedMover,
        log: LogWriter,
        operator: Operator,
        display: Display,
    ) -> None:
        self.driver = driver
        self.executor = executor
        self.mover = mover
        self.log = log
        self.operator = operator
        self.display = display

    def stop(self) -> DriverError | None:
        """Controlled stop; if even that fails, the emergency stop (the driver's error is
        returned: the stop did not happen as asked). No signal cuts it short: a second
        Ctrl-C during the stop aborts once the movers are stopped."""
        self.executor.forget_position()
        with shielded():
            try:
                self.driver.stop()
            except (DriverError, KeyboardInterrupt) as exc:  # no handler installed: Ctrl-C
                try:
                    self.driver.estop()
                except DriverError:
                    pass
                return exc if isinstance(exc, DriverError) else None
        return None

    def prepare(self) -> None:
        """Before the campaign: a fault or an e-stop reset, the movers referenced."""
        status = self.driver.status()
        if status.state in (State.FAULT, State.ESTOP):
            status = self._reset(status, "before the campaign")
        if status.state is State.UNREFERENCED:
            self._home("before the campaign")

    def pose(self, theta_deg: float) -> str:
        """The pose the potentiometers give now (`x 10.000 y -5.000 mm alpha 0.000 deg`),
        for the log's reasons: where the rig stopped, where it was left."""
        try:
            status = self.driver.status()
        except DriverError as exc:
            return f"a pose that cannot be read ({exc})"
        return pose_text(self.mover.rig, status.pot_mm(self.mover.rig), theta_deg)

    def where(self, theta_deg: float) -> str:
        """Where the rig is now, for the operator before a question after a stop: the pose
        the potentiometers give and the clearance of the standing pose to the nearest part."""
        try:
            status = self.driver.status()
        except DriverError as exc:
            return f"Where the rig is cannot be read: {exc}"
        rig = self.mover.rig
        pose = pose_text(rig, status.pot_mm(rig), theta_deg)
        check = self.mover.gate.check_positions([(steps_tuple(status.steps), theta_deg)])[0]
        clear = (
            f"{check.min_clearance_mm:.1f} mm clear of the nearest part ({check.nearest})"
            if check.ok
            else check.reason
        )
        return f"The rig is at {pose} (potentiometers); {clear}."

    def recover(self) -> str:
        """The reset (and homing) after a problem, '' once done, else why not; Ctrl-C there
        aborts at once."""
        with waiting():
            return self._recover_driver()

    def park_after_abort(self, approach: Approach, theta_deg: float | None) -> str:
        """The operator aborted choosing park: one checked route from where the movers are
        to park, no point on it. A refusal or a fault leaves them where they are: '' once
        parked, else why not."""
        if theta_deg is None:  # no run started: the path cannot be checked at a known theta
            why = "the sting tip mounted is not known yet"
            self.log.event("refused", f"park after the abort refused: {why}", "error")
            self.display.message(f"Park refused ({why}): the movers stay where they are.")
            return f"park refused ({why})"
        try:
            start = self.executor.position_steps()
            empty = Stops.build(keys=[], theta_deg=[], target_mm=[], allowed=[])
            route = plan_route(empty, self.mover.rig, approach, start, theta_deg, self.mover.gate)
            legs = [leg for leg in route.legs if leg.point is None]
            if route.problems:
                why = "; ".join(route.problems)
                self.log.event("refused", f"park after the abort refused: {why}", "error")
                self.display.message(f"Park refused ({why}): the movers stay where they are.")
                return f"park refused ({why})"
            self.log.event("park", f"to park after the abort ({self.decided()})")
            for leg in legs:
                self.mover.move(leg, Attempt("park", 0, 0, leg.theta_deg), Tally())
            return ""
        except (DriverError, UnsafeMove, KeyboardInterrupt, AbortSignal) as exc:
            self.stop()
            self.log.event("fault", f"park after the abort stopped: {exc}", "error")
            self.display.message(f"The move to park stopped ({exc}); the movers are stopped.")
            return f"the move to park stopped ({exc or type(exc).__name__})"

    def decided(self) -> str:
        """Who decided, for the log: the operator's name, and whether --yes did."""
        auto = "" if self.operator.interactive else " (--yes)"
        return f"decided by {self.operator.name}{auto}"

    def _recover_driver(self) -> str:
        """Clear the fault (and the host's latch) and reference again if the rig lost it,
        each on the operator's word; '' once done, else why the CTS is not recovered."""
        self.executor.forget_position()
        try:
            status = self.driver.status()
            if status.state in (State.FAULT, State.ESTOP):
                status = self._reset(status, "after the fault")
            else:  # a controlled stop: only the host's latch, if any, to clear
                self.log.event("reset", f"clearing the host's latch ({self.decided()})")
                status = self.driver.reset_fault()
            if status.state is State.UNREFERENCED:
                self._home("again after the fault")
            return ""
        except PromptAborted:  # a Ctrl-C at the question, and the operator aborted
            raise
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
        self.log.event("reset", f"resetting the CTS from {what} {when} ({self.decided()})")
        return self.driver.reset_fault()

    def _home(self, when: str) -> None:
        """Reference the movers on the operator's deliberate word, logged with who decided."""
        if not self.operator.permit(Action.HOME, "The movers are not referenced."):
            raise Aborted(self._refusal("the movers are not referenced", Action.HOME))
        self.log.event(
            "home", f"referencing the movers on the potentiometers {when} ({self.decided()})"
        )
        self.driver.home().wait(timeout_s=HOME_TIMEOUT_S)

    def _refusal(self, what: str, action: Action) -> str:
        """Why the session stops; under --yes, also how a person does what it would not."""
        if self.operator.interactive:
            return what
        how = {
            Action.RESET: "reset it at the terminal: cts run without --yes, and type 'reset'",
            Action.HOME: "home them with cts home, or cts run without --yes and type 'home'",
        }[action]
        return f"{what}: --yes never does that without a person; {how}"

"""A started move or homing that the caller polls or waits on, with a timeout on every wait."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import DriverTimeout, MotionAborted
from .status import State, Status, steps_tuple

if TYPE_CHECKING:
    from .host import HostDriver

_BUSY = (State.MOVING, State.STOPPING, State.REFERENCING)


class Operation:
    """Returned by `Driver.move_to` and `Driver.home`; the device is already executing it.

    `done()` polls the status once (cheap); `observe(status)` judges a status the
    caller read itself (a runner that samples anyway need not ask twice);
    `wait(timeout_s)` polls until the operation ends and returns the final status,
    or raises the typed error of whatever stopped it. A wait that runs out stops
    the movers (controlled stop) before raising DriverTimeout: nothing keeps
    moving unwatched.
    """

    def __init__(self, driver: HostDriver, kind: str, target: tuple[int, int, int] | None):
        self.driver = driver
        self.kind = kind  # "move" or "home"
        self.target = target
        self.final: Status | None = None

    def done(self) -> bool:
        """True once the operation has ended (raises its error if it ended badly)."""
        if self.final is not None:
            return True
        return self.observe(self.driver.status())

    def wait(self, timeout_s: float, poll_s: float | None = None) -> Status:
        """Block until the operation ends; `timeout_s` on the driver's clock (rig time)."""
        poll = poll_s if poll_s is not None else self.driver.poll_s
        deadline = self.driver.now_s() + timeout_s
        while self.final is None:
            if self.observe(self.driver.status()):
                break
            if self.driver.now_s() >= deadline:
                self.driver.stop()
                raise DriverTimeout(f"{self.kind} did not finish within {timeout_s:g} s; stopped")
            self.driver.sleep(poll)
        assert self.final is not None
        return self.final

    def observe(self, status: Status) -> bool:
        """Judge a status read after this operation began: True once it shows the end
        (then `final`), raising the typed error if it ended badly; False while busy."""
        if self.final is not None:
            return True
        if status.state in _BUSY:
            return False
        self.driver.raise_for_fault(status)
        if self.kind == "move" and steps_tuple(status.steps) != self.target:
            raise MotionAborted(
                f"move stopped short of its target at steps {steps_tuple(status.steps)}"
            )
        if self.kind == "home" and status.state is not State.IDLE:
            raise MotionAborted(f"homing ended in state {status.state.name}")
        self.final = status
        return True

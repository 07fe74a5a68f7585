"""The heartbeat thread and the caller's thread on one driver, interleaved at known points.

A link double whose commands block on events the test opens decides where the
heartbeat's transaction stands when the caller calls. The rule (drivers.host,
SharedState): a link failure the heartbeat sees first reaches the caller's
next call once, as the original typed error; later calls get DriverFailed;
the heartbeat never takes that report; commands never overlap on the link;
and estop() never waits for a transaction in progress.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import pytest
from backends import RIG, wait_until

from cts_core.steps import StepTargets
from drivers.errors import DriverFailed, LinkLost
from drivers.host import HostDriver, SharedState
from drivers.link import HOST_TIME, ProbeResult, TransportClosed
from drivers.messages import ACK, Command, Op, Reply
from drivers.status import Fault, Identity, PotCounts, State, Status, Switches

PERIOD_S = 0.01  # the heartbeat is due 10 ms after the last answered command
WAIT_S = 10.0  # a generous bound on waits for the other thread, never a timing assertion
TARGET = StepTargets(dx_steps=4000, dyf_steps=1000, dym_steps=1000)
IDLE = Status(
    state=State.IDLE,
    steps=StepTargets(0, 0, 0),
    pot_counts=PotCounts(0, 0, 0),
    switches=Switches(),
    fault=Fault.NONE,
    fault_axis=None,
    last_seq=-1,
    time_s=0.0,
)


class Gate:
    """Where a thread stops until the test opens it; then it raises `error`, if any."""

    def __init__(self, error: Exception | None = None) -> None:
        self.error = error
        self.entered = threading.Event()
        self.opened = threading.Event()

    def pass_through(self) -> None:
        self.entered.set()
        assert self.opened.wait(WAIT_S), "the test never opened the gate"
        if self.error is not None:
            raise self.error

    def wait_entered(self) -> None:
        assert self.entered.wait(WAIT_S), "no thread reached the gate"


class GatedLink:
    """A Link double: every command answers at once unless a gate waits for it."""

    name = "gated"
    time_base = HOST_TIME

    def __init__(self) -> None:
        self.heartbeat_period_s: float | None = PERIOD_S
        self.gates: dict[Op, Gate] = {}  # the next command with this op passes this gate
        self.estop_gate: Gate | None = None  # the next e-stop passes this gate
        self.calls: list[tuple[str, Op]] = []  # (thread name, op) of every transact
        self.estops = 0
        self.overlaps = 0
        self._in_flight = 0
        self._mutex = threading.Lock()
        self._last_sent_s = time.monotonic()

    def open(self) -> None:
        pass

    def transact(self, command: Command) -> Reply:
        with self._mutex:
            self._in_flight += 1
            self.overlaps += self._in_flight > 1
            self.calls.append((threading.current_thread().name, command.op))
            gate = self.gates.pop(command.op, None)
        try:
            if gate is not None:
                gate.pass_through()
            with self._mutex:
                self._last_sent_s = time.monotonic()
            if command.op is Op.HELLO:
                return Reply(identity=Identity("gated", "2.0.0", 2, 0.3))
            if command.op is Op.STATUS:
                return Reply(status=IDLE)
            return ACK
        finally:
            with self._mutex:
                self._in_flight -= 1

    def probe(self) -> ProbeResult:
        return ProbeResult.SILENT  # the double's failures are the port's: nothing answers

    def quiet_for_s(self) -> float:
        with self._mutex:
            return time.monotonic() - self._last_sent_s

    def send_estop(self) -> None:
        with self._mutex:
            self.estops += 1
            gate, self.estop_gate = self.estop_gate, None
        if gate is not None:
            gate.pass_through()

    def now_s(self) -> float:
        return 0.0

    def sleep(self, duration_s: float) -> None:
        pass

    def close(self) -> None:
        pass

    def ops_after(self, index: int) -> list[tuple[str, Op]]:
        with self._mutex:
            return self.calls[index:]


class InThread:
    """Runs one driver call on its own thread; `result()` is what it raised."""

    def __init__(self, call: Callable[[], object]) -> None:
        self.raised: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(call,), name="caller")
        self._thread.start()

    def _run(self, call: Callable[[], object]) -> None:
        try:
            call()
        except BaseException as exc:  # handed to the test thread
            self.raised = exc

    def still_waiting(self) -> bool:
        self._thread.join(0.05)
        return self._thread.is_alive()

    def result(self) -> BaseException | None:
        self._thread.join(WAIT_S)
        assert not self._thread.is_alive(), "the caller's call never returned"
        return self.raised


CALLS: dict[str, Callable[[HostDriver], object]] = {
    "status": lambda d: d.status(),
    "home": lambda d: d.home(),
    "move_to": lambda d: d.move_to(TARGET),
    "stop": lambda d: d.stop(timeout_s=1.0),
    "reset_fault": lambda d: d.reset_fault(),
}


@pytest.fixture
def gated():
    link = GatedLink()
    driver = HostDriver(link, RIG)
    yield link, driver
    for gate in [*link.gates.values(), link.estop_gate]:
        if gate is not None:
            gate.opened.set()
    driver.close()


def heartbeat_ended(driver: HostDriver) -> None:
    wait_until(lambda: not driver.heartbeat_alive, WAIT_S, "the heartbeat thread's end")


def assert_reported_once_then_failed(driver: HostDriver, first: BaseException | None) -> None:
    assert isinstance(first, LinkLost) and not isinstance(first, DriverFailed), first
    assert "unplugged" in str(first)  # the original error, not a later summary
    for call in CALLS.values():
        with pytest.raises(DriverFailed):
            call(driver)


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("point", ["in its transaction", "in its e-stop", "after it ended"])
def test_a_failure_the_heartbeat_saw_reaches_the_callers_next_call_once(gated, call, point):
    link, driver = gated
    beat = link.gates[Op.HEARTBEAT] = Gate(TransportClosed("unplugged"))
    estop = link.estop_gate = Gate()
    driver.connect()
    beat.wait_entered()  # the heartbeat's transaction is on the link, the driver's turn taken
    after_failure = len(link.calls)
    if point == "in its transaction":
        caller = InThread(lambda: CALLS[call](driver))
        assert caller.still_waiting()  # its turn comes after the heartbeat's
        beat.opened.set()
        estop.opened.set()
    elif point == "in its e-stop":
        beat.opened.set()
        estop.wait_entered()  # the failure is latched; the heartbeat is e-stopping
        caller = InThread(lambda: CALLS[call](driver))
        estop.opened.set()
    else:
        beat.opened.set()
        estop.opened.set()
        heartbeat_ended(driver)
        caller = InThread(lambda: CALLS[call](driver))
    assert_reported_once_then_failed(driver, caller.result())
    heartbeat_ended(driver)
    assert link.ops_after(after_failure) == []  # nothing sent after the failure
    assert link.estops == 1 and link.overlaps == 0


def test_a_failure_the_caller_saw_is_not_reported_again(gated):
    link, driver = gated
    driver.connect()
    status = link.gates[Op.STATUS] = Gate(TransportClosed("unplugged"))
    caller = InThread(driver.status)
    status.wait_entered()  # the caller's transaction holds the link
    # Let the heartbeat come due (and queue for its turn) before the caller fails.
    wait_until(lambda: link.quiet_for_s() > 5 * PERIOD_S, what="heartbeat due")
    after_failure = len(link.calls)
    status.opened.set()
    assert_reported_once_then_failed(driver, caller.result())
    assert link.ops_after(after_failure) == []  # the heartbeat sent nothing after it
    assert link.overlaps == 0


def test_estop_does_not_wait_for_the_heartbeats_transaction(gated):
    link, driver = gated
    beat = link.gates[Op.HEARTBEAT] = Gate()
    driver.connect()
    beat.wait_entered()
    caller = InThread(driver.estop)
    assert caller.result() is None  # returned while the heartbeat still holds the link
    assert link.estops == 1
    beat.opened.set()
    with pytest.raises(DriverFailed, match="emergency stop"):
        driver.move_to(TARGET)


def test_the_heartbeat_never_takes_the_callers_report():
    state = SharedState()
    lost = LinkLost("unplugged")
    assert state.latch_link_failure(lost, by_heartbeat=True) is lost
    assert state.latch_link_failure(LinkLost("later"), by_heartbeat=False).args == ("later",)
    for _ in range(3):  # the heartbeat running into the latch again and again
        assert isinstance(state.link_error(by_heartbeat=True), DriverFailed)
    assert state.link_error(by_heartbeat=False) is lost  # the first failure, kept
    error = state.link_error(by_heartbeat=False)
    assert isinstance(error, DriverFailed) and "unplugged" in str(error)


def test_no_error_before_a_failure():
    state = SharedState()
    assert state.link_error(by_heartbeat=False) is None
    assert not state.link_failed()

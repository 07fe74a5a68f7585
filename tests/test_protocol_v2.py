"""Protocol 2's device rules (`DeviceCore`) and host rules (`RetryingLink`, `SimLink`,
`HostDriver`): the sequence rule, sessions and the controller, lost replies.

The serial wire's own rules are in test_protocol_v2_serial.py.
"""

from __future__ import annotations

import pytest
from backends import RIG

from cts_core.steps import StepTargets
from drivers.errors import DeviceFault, SequenceOutOfStep
from drivers.host import HostDriver
from drivers.link import ProbeResult, ReplyTimeout, RetryingLink
from drivers.messages import ACK, Command, Nak, Op, Reply, SequenceNumbers
from drivers.sim.clock import VirtualClock
from drivers.sim.device import PROTOCOL_VERSION, DeviceCore
from drivers.sim.link import SimLink
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams
from drivers.status import CONTROLLER, OBSERVER, Fault, Identity, State, Status

HELLO = Command(Op.HELLO)
STATUS = Command(Op.STATUS)
HOME = Command(Op.HOME)
STOP = Command(Op.STOP)
RESET = Command(Op.RESET)
FAR = Command(Op.MOVE, (20000, 0, 0))  # 20 mm on the ttp rig's X: a move of a while


class Wall:
    """A wall clock the test moves by hand (the watchdog's and the idle timeout's)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def device(wall: Wall | None = None, heartbeat_timeout_s: float | None = None) -> DeviceCore:
    clock = VirtualClock()
    params = SimParams(initial_mm=(10.0, 0.0, 0.0))
    if wall is None:
        return sim_device(RIG, clock, params, heartbeat_timeout_s=heartbeat_timeout_s)
    return sim_device(RIG, clock, params, heartbeat_timeout_s=heartbeat_timeout_s, wall_s=wall)


def referenced(wall: Wall | None = None) -> tuple[DeviceCore, int]:
    """A device after HELLO and a finished HOME; returns it and NEXT."""
    dev = device(wall)
    assert dev.handle(0, HELLO).identity is not None
    assert dev.handle(1, HOME).ok
    dev.model.clock.sleep(1.0)
    dev.tick()
    assert dev.model.state is State.IDLE
    return dev, 2


def moves(dev: DeviceCore) -> int:
    return len(dev.model.moves_started)


# --- the sequence rule -------------------------------------------------------------------


def test_hello_reports_protocol_2_next_and_the_role():
    dev = device()
    ident = dev.handle(0, HELLO).identity
    assert ident is not None
    assert (ident.protocol_version, ident.next_seq, ident.role) == (2, 1, CONTROLLER)
    assert PROTOCOL_VERSION == 2


def test_a_fresh_command_must_carry_next_and_anything_else_is_stale():
    dev = device()
    dev.handle(0, HELLO)
    assert dev.handle(5, HOME).nak is Nak.STALE  # not NEXT (1)
    assert dev.handle(0, HOME).nak is Nak.STALE  # N itself, nothing stored
    assert dev.model.state is State.UNREFERENCED
    assert dev.handle(1, HOME).ok
    assert dev.next_seq == 2


def test_last_never_reports_a_read_only_command():
    dev, nxt = referenced()
    status = dev.handle(0x77, STATUS).status
    assert status is not None and status.last_seq == 1  # HOME's, not STATUS's own 0x77
    assert dev.handle(0x78, Command(Op.HEARTBEAT)).ok
    assert dev.handle(0x79, STATUS).status.last_seq == 1  # type: ignore[union-attr]
    assert dev.next_seq == nxt  # read-only commands never move N


def test_a_refusal_of_its_own_consumes_the_number_but_not_last():
    dev = device()
    dev.handle(0, HELLO)
    assert dev.handle(1, FAR).nak is Nak.NOT_REFERENCED
    assert dev.next_seq == 2
    assert dev.status().last_seq == -1
    assert dev.handle(1, FAR).nak is Nak.NOT_REFERENCED  # a duplicate: the stored reply


def test_numbers_wrap_from_ff_to_00():
    dev, _ = referenced()
    seq = 2
    for _ in range(300):
        assert dev.handle(seq, STOP).ok
        seq = (seq + 1) % 256
    assert dev.next_seq == seq
    assert dev.handle((seq - 2) % 256, STOP).nak is Nak.STALE


@pytest.mark.parametrize("point", ["before", "during", "after", "after STOP", "after e-stop"])
def test_a_stale_move_never_moves_the_rig(point):
    """The v1 finding: `14 MOVE` resent after `30 STOP` was answered OK and the rig moved."""
    dev, seq = referenced()
    old = Command(Op.MOVE, (15000, 0, 0))
    if point == "before":
        assert dev.handle((seq + 5) % 256, old).nak is Nak.STALE  # from the future
        assert dev.handle((seq - 1) % 256, old).nak is Nak.STALE  # N, but not the stored one
        assert moves(dev) == 0
        return
    assert dev.handle(seq, old).ok
    started = moves(dev)
    if point == "after":
        dev.model.clock.sleep(10.0)
        dev.tick()
    if point == "after STOP":
        assert dev.handle(seq + 1, STOP).ok
    if point == "after e-stop":
        dev.estop()
    answer = dev.handle(seq, old).nak
    if point in ("during", "after"):
        assert answer is None  # a duplicate: the stored OK, nothing redone
    elif point == "after STOP":
        assert answer is Nak.STALE
    else:
        assert answer is Nak.ESTOP  # never the stored OK after an e-stop
    assert moves(dev) == started


def test_the_interrupted_move_resent_after_estop_and_reset_is_stale():
    dev, seq = referenced()
    assert dev.handle(seq, FAR).ok
    dev.estop()
    assert dev.handle(seq, FAR).nak is Nak.ESTOP
    # The host resets and homes (fresh numbers); the old MOVE stays dead.
    assert dev.handle(seq + 1, RESET).ok
    assert dev.handle(seq + 1, RESET).ok  # a duplicate RESET: its stored OK
    assert dev.handle(seq, FAR).nak is Nak.STALE
    assert moves(dev) == 1


def test_a_stored_ok_after_a_fault_answers_the_fault():
    dev, seq = referenced()
    assert dev.handle(seq, FAR).ok
    dev.model.presence = True
    dev.tick()  # the presence sensor halts the move: FAULT
    assert dev.model.state is State.FAULT
    assert dev.handle(seq, FAR).nak is Nak.FAULT
    dev.model.presence = False
    assert dev.handle(seq + 1, RESET).ok
    assert dev.handle(seq, FAR).nak is Nak.STALE
    assert moves(dev) == 1


def test_a_new_session_cannot_replay_the_last_one():
    """N survives HELLO: the previous session's MOVE is stale for the next."""
    dev, seq = referenced()
    assert dev.handle(seq, FAR).ok
    dev.model.clock.sleep(10.0)
    dev.tick()
    dev.connection_closed(0)
    ident = dev.handle(0, HELLO).identity
    assert ident is not None and ident.next_seq == seq + 1
    assert dev.handle(seq, FAR).ok  # the same command and number: a duplicate, not a move
    assert dev.handle(0, FAR).nak is Nak.STALE
    assert moves(dev) == 1


# --- sessions: the controller and the observers ----------------------------------------


def test_the_first_hello_takes_the_controller_role_and_others_observe():
    dev, seq = referenced()
    dev.connection_opened(7)
    ident = dev.handle(0, HELLO, connection=7).identity
    assert ident is not None and ident.role == OBSERVER
    assert dev.handle(0, STATUS, connection=7).status is not None  # observers may look
    for command in (Command(Op.HEARTBEAT), HOME, FAR, STOP, RESET):
        assert dev.handle(seq, command, connection=7).nak is Nak.CONTROLLER
    assert moves(dev) == 0 and dev.next_seq == seq
    assert dev.handle(0, HELLO).identity.role == CONTROLLER  # type: ignore[union-attr]


def test_observers_frames_do_not_feed_the_watchdog_but_their_estop_acts():
    wall = Wall()
    dev, seq = referenced(wall)
    dev.heartbeat_timeout_s = 0.5
    assert dev.handle(seq, FAR).ok
    dev.connection_opened(3)
    for _ in range(8):
        wall.t += 0.1
        dev.handle(0, STATUS, connection=3)
    dev.tick()
    assert dev.model.fault is Fault.HEARTBEAT
    dev.estop()  # whoever sent it
    assert dev.model.state is State.ESTOP


def test_closing_or_idling_releases_the_controller_role():
    wall = Wall()
    dev, seq = referenced(wall)
    dev.connection_opened(2)
    assert dev.handle(0, HELLO, connection=2).identity.role == OBSERVER  # type: ignore[union-attr]
    dev.connection_closed(0)
    ident = dev.handle(0, HELLO, connection=2).identity
    assert ident is not None and ident.role == CONTROLLER and ident.next_seq == seq
    wall.t += 5.1  # silent longer than the idle timeout
    assert dev.idle_s(2) > 5.0
    assert dev.controller is None
    assert dev.handle(seq, HOME, connection=2).nak is Nak.CONTROLLER


# --- the host: numbering, lost replies, e-stop during an exchange ------------------------


def test_host_numbering_acting_commands_consume_next_and_read_only_ones_count_their_own():
    numbers = SequenceNumbers()
    assert numbers.take(HELLO) == 0  # the HELLO that opens the session
    numbers.settle(HELLO, Reply(identity=Identity("d", "2.0.0", 2, 0.5, next_seq=0xFF)))
    assert numbers.take(STATUS) == 1  # read-only: the host's own count, not NEXT
    numbers.settle(STATUS, Reply())
    assert numbers.take(HOME) == 0xFF
    numbers.settle(HOME, Reply(nak=Nak.BUSY))  # accepted: its own refusal
    assert numbers.take(HOME) == 0x00
    numbers.settle(HOME, Reply(nak=Nak.STALE))  # not accepted: the number stays
    assert numbers.take(HOME) == 0x00
    assert numbers.take(Command(Op.HEARTBEAT)) == 2  # every read-only exchange a new one


def test_two_read_only_exchanges_within_256_never_share_a_number():
    numbers = SequenceNumbers()
    taken = [numbers.take(STATUS if n % 3 else Command(Op.HEARTBEAT)) for n in range(256)]
    assert sorted(taken) == list(range(256))
    assert numbers.take(STATUS) == taken[0]  # the 257th: the count wraps, FF to 00


def sim_driver(dev: DeviceCore) -> HostDriver:
    driver = HostDriver(SimLink(dev, dev.model.clock), RIG)
    driver.connect()
    return driver


def test_a_lost_ok_is_recovered_through_last_without_a_second_frame():
    dev = device()
    driver = sim_driver(dev)
    driver.home().wait(timeout_s=5)
    sent: list[Command] = []
    original = dev.handle

    def handle(seq: int, command: Command, connection: int = 0) -> Reply:
        sent.append(command)
        return original(seq, command, connection)

    dev.handle = handle  # type: ignore[method-assign]
    dev.link_faults.drop_replies = 1  # the MOVE's OK is lost
    op = driver.move_to(StepTargets(20000, 0, 0))
    assert [c.op for c in sent] == [Op.MOVE, Op.STATUS]  # asked, not resent
    op.wait(timeout_s=30)
    assert dev.model.moves_started == [(20000, 0, 0)]
    driver.close()


class ScriptedWire(RetryingLink[str, object]):
    """Each attempt reads the next list of `script`; an exhausted list is the deadline.
    `on_receive` runs as the host starts reading an attempt's answer (outside the link's
    locks: another thread's moment)."""

    def __init__(self, script: list[list[object]]) -> None:
        super().__init__("scripted", reply_timeout_s=0.01, retries=3, heartbeat_period_s=None)
        self.script = list(script)
        self.sent: list[str] = []
        self._incoming: list[object] = []
        self.on_receive = lambda: None

    def _encode(self, seq: int, command: Command) -> list[str]:
        return [f"{seq:02X} {command.op.name}"]

    def _send(self, frame: str) -> None:
        self.sent.append(frame)
        self._incoming = list(self.script.pop(0)) if self.script else []

    def _receive(self, deadline: float) -> object | None:
        self.on_receive()
        return self._incoming.pop(0) if self._incoming else None

    def _reply_reader(self, seq: int, command: Command):  # type: ignore[no-untyped-def]
        return lambda frame: frame

    def _send_estop_frame(self) -> None:
        self.sent.append("ESTOP")

    def now_s(self) -> float:
        return 0.0


def a_status(state: State, last_seq: int) -> Reply:
    status = device().status()
    return Reply(status=Status(**{**status.__dict__, "state": state, "last_seq": last_seq}))


def an_id(next_seq: int, role: str = CONTROLLER) -> Reply:
    return Reply(identity=Identity("scripted", "2.0.0", 2, 0.5, next_seq=next_seq, role=role))


def test_the_link_asks_status_before_resending_and_takes_last_as_the_ok():
    wire = ScriptedWire([[], [a_status(State.MOVING, 1)]])
    assert wire.transact(FAR) is ACK
    assert wire.sent == ["01 MOVE", "00 STATUS"]  # the probe: a read-only number of its own
    wire.script = [[ACK]]
    assert wire.transact(HOME) is ACK  # the next number: 02, the MOVE consumed 01
    assert wire.sent[-1] == "02 HOME"


def test_the_link_resends_when_last_is_another_number():
    wire = ScriptedWire([[], [a_status(State.IDLE, -1)], [ACK]])
    assert wire.transact(FAR) is ACK
    assert wire.sent == ["01 MOVE", "00 STATUS", "01 MOVE"]


def test_a_status_that_goes_unanswered_settles_nothing_and_the_command_is_resent():
    wire = ScriptedWire([[], [], [ACK]])  # the MOVE's reply lost, then the STATUS's too
    assert wire.transact(FAR) is ACK
    assert wire.sent == ["01 MOVE", "00 STATUS", "01 MOVE"]  # one STATUS, then the resend


@pytest.mark.parametrize("state", [State.ESTOP, State.FAULT])
@pytest.mark.parametrize("device_next", [1, 2], ids=["never-arrived", "reply-lost"])
def test_a_lost_move_reply_then_estop_or_fault_rereads_next_with_hello(state, device_next):
    """Issue 24 #9: `03 MOVE` lost, `STATUS` says FAULT; the host cannot know whether the
    device took 03. It sends HELLO next and numbers from the NEXT it reports."""
    wire = ScriptedWire([[], [a_status(state, -1)], [an_id(device_next)], [ACK]])
    assert wire.transact(FAR).nak is Nak[state.name]  # that state's NAK, never resent
    assert wire.sent == ["01 MOVE", "00 STATUS", "01 HELLO"]
    assert wire.transact(RESET) is ACK
    assert wire.sent[-1] == f"{device_next:02X} RESET"  # the device's NEXT, whichever it was


def test_a_move_is_never_resent_after_the_host_sent_the_estop_during_its_exchange():
    wire = ScriptedWire([[], [an_id(1)]])
    wire.on_receive = lambda: wire.send_estop() if wire.sent == ["01 MOVE"] else None
    assert wire.transact(FAR).nak is Nak.ESTOP
    assert wire.sent == ["01 MOVE", "ESTOP", "00 HELLO"]  # no resend; NEXT read again


def test_a_hello_that_finds_another_controller_turns_the_answer_into_controller():
    wire = ScriptedWire([[], [a_status(State.ESTOP, -1)], [an_id(9, OBSERVER)]])
    assert wire.transact(FAR).nak is Nak.CONTROLLER


def test_read_only_commands_are_resent_without_asking():
    wire = ScriptedWire([[], [], [], []])
    with pytest.raises(ReplyTimeout):
        wire.transact(STATUS)
    assert wire.sent == ["00 STATUS"] * 4


def test_the_probe_after_the_last_retry_is_one_heartbeat_once():
    for answers, result in (([ACK], ProbeResult.ANSWERED), ([], ProbeResult.SILENT)):
        wire = ScriptedWire([answers])
        assert wire.probe() is result
        assert wire.sent == ["00 HEARTBEAT"]


def test_the_host_refuses_protocol_1_and_the_observer_role():
    class Old(SimLink):
        def __init__(self, role: str, protocol: int) -> None:
            super().__init__(device(), VirtualClock())
            self.answer = Identity("old", "1.0.0", protocol, 0.5, next_seq=1, role=role)

        def transact(self, command: Command) -> Reply:
            return Reply(identity=self.answer)

    with pytest.raises(DeviceFault, match="speaks protocol 1, this host speaks 2: update"):
        HostDriver(Old(CONTROLLER, 1), RIG).connect()
    with pytest.raises(DeviceFault, match="another host controls"):
        HostDriver(Old(OBSERVER, 2), RIG).connect()


def test_a_stale_answer_latches_the_host_and_a_stale_stop_is_followed_by_the_estop():
    dev = device()
    driver = sim_driver(dev)
    driver.home().wait(timeout_s=5)
    # A second host on the same line (one connection: the device cannot tell them apart)
    # reads NEXT and sends its own commands: the first host's numbering is out of step.
    other = SimLink(dev, dev.model.clock)
    for _ in range(7):
        assert other.transact(STOP).ok
    with pytest.raises(SequenceOutOfStep, match="sequence out of step"):
        driver.stop()
    assert dev.model.state is State.ESTOP

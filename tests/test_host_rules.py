"""The host rules of docs/serial-protocol.md and docs/can-protocol.md, each with the wire
trace as evidence: a fault-injecting device answers, and the test asserts exactly what
the host sends next (issue 24's findings 1-3, 9 and 10)."""

from __future__ import annotations

import threading
import time

import pytest
from backends import BACKENDS, WIRED, Rigged, start, wait_until

from cts_core.steps import StepTargets
from drivers.can.bus import BusReader
from drivers.errors import (
    CommandRefused,
    CorruptLink,
    DriverFailed,
    LinkLost,
    NotController,
    SequenceOutOfStep,
)
from drivers.link import ESTOP_SENT, TransportClosed
from drivers.messages import Command, Nak, Op, Reply
from drivers.sim.faults import LinkFaults
from drivers.status import Fault, State

FAR = StepTargets(dx_steps=12000, dyf_steps=2000, dym_steps=4000)  # seconds of rig time
NEAR = StepTargets(dx_steps=2400, dyf_steps=0, dym_steps=0)


@pytest.fixture(params=BACKENDS)
def rigged(request):
    rig = start(request.param, scale=1.0)
    rig.driver.heartbeat_enabled = False  # the test's frames alone, in the order it sends
    yield rig
    rig.close()


def host_frames(rig: Rigged, since: float) -> list[str]:
    """What the host put on the wire after `since`: the commands by name, "ESTOP" for the
    e-stop (the trace has every frame; a CAN move is its two halves, named once)."""
    out: list[str] = []
    sent = iter(rig.sent)
    for t, who, frame in rig.trace:
        if who != "host":
            continue
        if frame == ESTOP_SENT:
            if t >= since:
                out.append("ESTOP")
            continue
        if _is_move_a(frame):
            continue  # the MoveA of a CAN move: its MoveB names the command
        command = next(sent)
        if t >= since:
            out.append(command.op.name)
    return out


def _is_move_a(frame: object) -> bool:
    return getattr(frame, "arbitration_id", None) == 0x102


def mark() -> float:
    return time.monotonic()


def settle_wire(rig: Rigged) -> None:
    """Long enough for anything the host might still send to be on the trace."""
    time.sleep(3 * rig.driver.link.reply_timeout_s + 0.05)  # type: ignore[attr-defined]


def fail_with(rig: Rigged, command: Op, answer: Nak) -> None:
    """From now on the device answers `command` with `answer` (and does nothing else)."""
    original = rig.device.handle

    def handle(seq: int, c: Command, connection: int = 0) -> Reply:
        if c.op is command:
            return Reply(nak=answer)
        return original(seq, c, connection)

    rig.device.handle = handle  # type: ignore[method-assign]


# --- 1. NAK CONTROLLER: stop with an error, send no e-stop ---------------------------------


def test_nak_controller_sends_no_e_stop_not_even_when_the_caller_asks(rigged):
    fail_with(rigged, Op.MOVE, Nak.CONTROLLER)
    with rigged.driver.holding_link(), pytest.raises(NotController, match="another host"):
        t = mark()
        rigged.driver.move_to(NEAR)
    rigged.driver.estop()  # what a runner does after a failure: the rig is not ours
    rigged.driver.close()
    settle_wire(rigged)
    assert host_frames(rigged, t) == ["MOVE"]  # and nothing after it
    assert rigged.device.model.state is State.IDLE  # the other host's rig, untouched
    with pytest.raises(DriverFailed):
        rigged.driver.status()


def test_nak_controller_to_the_heartbeat_sends_no_e_stop_either():
    rig = start("serial-pty", scale=1.0)
    try:
        fail_with(rig, Op.HEARTBEAT, Nak.CONTROLLER)
        t = mark()
        wait_until(lambda: rig.driver.link_failed, what="the heartbeat's NAK")
        with pytest.raises(NotController):
            rig.driver.status()
        rig.driver.estop()
        settle_wire(rig)
        assert set(host_frames(rig, t)) == {"HEARTBEAT"}
    finally:
        rig.close()


def test_a_stop_answered_stale_is_followed_by_the_e_stop(rigged):
    op = rigged.driver.move_to(FAR)
    fail_with(rigged, Op.STOP, Nak.STALE)
    with rigged.driver.holding_link(), pytest.raises(SequenceOutOfStep, match="out of step"):
        t = mark()
        rigged.driver.stop()
    assert host_frames(rigged, t) == ["STOP", "ESTOP"]
    wait_until(lambda: rigged.device.model.state is State.ESTOP, what="e-stop")
    del op


# --- 2 and 3. After the last retry: the e-stop once, one HB, once -------------------------


def test_a_silent_device_gets_the_e_stop_and_one_probe(rigged):
    with rigged.driver.holding_link(), pytest.raises(LinkLost, match="went silent"):
        rigged.device.link_faults.drop_replies = 1000  # silent from the MOVE on
        t = mark()
        rigged.driver.move_to(FAR)
    settle_wire(rigged)
    # The first try, three rounds of (STATUS, resend), the e-stop, one HB; nothing more.
    assert host_frames(rigged, t) == ["MOVE", *["STATUS", "MOVE"] * 3, "ESTOP", "HEARTBEAT"]
    assert rigged.device.model.moves_started[-1] == (12000, 2000, 4000)
    assert len(rigged.device.model.moves_started) == 1  # the resends were duplicates


def test_a_corrupt_link_gets_the_e_stop_once_and_one_probe(rigged):
    """Every reply's CRC wrong: each attempt ends at once (resend at once, no STATUS: the
    device answered), then the e-stop once and one HB, whose reply is damaged too."""
    with rigged.driver.holding_link(), pytest.raises(CorruptLink, match="damaged"):
        rigged.device.link_faults.corrupt_replies = 1000
        t = mark()
        rigged.driver.move_to(FAR)
    rigged.driver.close()
    settle_wire(rigged)
    assert host_frames(rigged, t) == ["MOVE"] * 4 + ["ESTOP", "HEARTBEAT"]
    assert rigged.device.model.state is State.ESTOP
    assert len(rigged.device.model.moves_started) == 1


def test_a_status_that_goes_unanswered_settles_nothing_and_the_command_is_resent(rigged):
    with rigged.driver.holding_link():
        rigged.device.link_faults.drop_replies = 2  # the MOVE's OK, then the STATUS's answer
        t = mark()
        op = rigged.driver.move_to(NEAR)
        assert host_frames(rigged, t) == ["MOVE", "STATUS", "MOVE"]  # the duplicate's OK
    op.wait(timeout_s=30)
    assert rigged.device.model.moves_started == [(2400, 0, 0)]


# --- 9. A lost reply, then ESTOP or FAULT: HELLO reads NEXT again ----------------------------


@pytest.mark.parametrize("lost", ["command", "reply"])
def test_a_lost_move_then_a_fault_rereads_next_and_numbers_from_it(rigged, lost):
    """`03 MOVE` lost (on its way in, or its reply on the way out), `STATUS` says FAULT
    INTERNAL: the host cannot know whether the device took 03. It sends HELLO next, and
    its next acting command carries the NEXT that HELLO reports: never STALE."""
    with rigged.driver.holding_link(), pytest.raises(CommandRefused) as refused:
        with rigged.device.lock:
            rigged.device.model.halt(Fault.INTERNAL)  # the host has not seen it yet
        faults: LinkFaults = rigged.device.link_faults
        if lost == "command":
            faults.lose_commands = 1
        else:
            faults.drop_replies = 1
        t = mark()
        rigged.driver.move_to(NEAR)
    assert refused.value.code == "FAULT"
    assert host_frames(rigged, t) == ["MOVE", "STATUS", "HELLO"]
    expected_next = rigged.device.next_seq
    assert rigged.driver.reset_fault().state is State.IDLE  # RESET at the device's NEXT
    assert host_frames(rigged, t)[3:] == ["RESET", "STATUS"]
    assert rigged.device.next_seq == (expected_next + 1) % 256  # taken fresh
    assert rigged.device.model.moves_started == []


def test_a_move_cut_by_the_hosts_own_e_stop_rereads_next_before_anything_else():
    rig = start("sim", scale=1.0)
    try:
        faults = rig.device.link_faults
        faults.drop_replies = 1  # the MOVE's OK lost: the exchange goes on past the e-stop
        original = rig.device.handle

        def handle(seq: int, c: Command, connection: int = 0) -> Reply:
            reply = original(seq, c, connection)
            if c.op is Op.MOVE:
                rig.driver.estop()  # the operator's e-stop, mid-exchange
            return reply

        rig.device.handle = handle  # type: ignore[method-assign]
        t = mark()
        with pytest.raises(CommandRefused) as refused:
            rig.driver.move_to(NEAR)
        assert refused.value.code == "ESTOP"
        assert host_frames(rig, t) == ["MOVE", "ESTOP", "HELLO"]  # never resent
    finally:
        rig.close()


# --- 10. Heartbeat timing: after a period of the host's own silence, never sooner ----------


@pytest.mark.parametrize("kind", WIRED)
def test_a_heartbeat_never_follows_the_hosts_last_frame_sooner_than_its_period(kind):
    rig = start(kind, scale=20.0)
    try:
        period = rig.driver.link.heartbeat_period_s
        assert period is not None
        for _ in range(3):  # lost replies: the host waits a reply timeout, then goes on
            rig.device.link_faults.drop_replies = 1
            rig.driver.move_to(NEAR).wait(timeout_s=30)
            rig.driver.move_to(StepTargets(2000, 0, 0)).wait(timeout_s=30)
        time.sleep(4 * period)  # and a few beats of nothing but the heartbeat
        sent = [(t, f) for t, who, f in rig.trace if who == "host" and f != ESTOP_SENT]
        beats = [i for i, (_, f) in enumerate(sent) if _is_heartbeat(f)]
        assert len(beats) >= 3
        gaps = [sent[i][0] - sent[i - 1][0] for i in beats if i > 0]
        assert min(gaps) >= period - 0.002  # the trace's own time stamps: a lower bound
    finally:
        rig.close()


def _is_heartbeat(frame: object) -> bool:
    if isinstance(frame, bytes):
        return frame.split(b"*")[0].endswith(b" HB")
    data = getattr(frame, "data", b"")
    return getattr(frame, "arbitration_id", None) == 0x101 and data[1] == int(Op.HEARTBEAT)


class _StuckBus:
    """A bus whose recv ignores its timeout and blocks until the test releases it (the
    way python-can's serial interface blocks for its port's own timeout)."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.in_recv = threading.Event()
        self.returned = threading.Event()

    def recv(self, timeout: float | None = None) -> None:
        self.in_recv.set()
        self.release.wait()
        self.returned.set()
        raise OSError("bus closed")


def test_the_can_reply_wait_has_the_hosts_deadline_whatever_the_interfaces_read():
    bus = _StuckBus()
    reader = BusReader(bus, "test-stuck")  # type: ignore[arg-type]
    try:
        assert bus.in_recv.wait(5.0)
        assert reader.get(time.monotonic() + 0.01) is None  # the deadline held...
        assert not bus.returned.is_set()  # ...while the interface's read still blocks
        bus.release.set()
        with pytest.raises(OSError, match="bus closed"):  # a failed bus reaches the reader
            reader.get(time.monotonic() + 5.0)
    finally:
        bus.release.set()
        reader.stop()


# --- read-only: a second host beside a campaign (issue 23 #18) ------------------------------


@pytest.mark.parametrize("kind", ["serial-tcp", "can"])
def test_a_read_only_host_beside_a_campaign_sends_nothing_but_read_only_commands(kind):
    """On a TCP connection it is an observer; on CAN (one bus, one connection) the device
    cannot tell it apart, so it must never act: HELLO and STATUS only, no heartbeat, no
    stop at close even while the campaign's move runs, no e-stop on a failure."""
    from drivers.options import CanOptions, SerialOptions
    from drivers.uri import make_driver

    campaign = start(kind, scale=1.0)
    try:
        if kind == "can":
            spec, options = campaign.driver.link.name, CanOptions()  # type: ignore[attr-defined]
        else:
            spec, options = f"serial:socket://127.0.0.1:{campaign.server.port}", SerialOptions()
        op = campaign.driver.move_to(FAR)  # seconds of motion
        before = len(campaign.device.received)
        looker = make_driver(spec, campaign.driver.rig, options=options)
        looker.connect(read_only=True)
        assert looker.status().state is State.MOVING
        for act in (lambda: looker.move_to(NEAR), looker.stop, looker.reset_fault):
            with pytest.raises(DriverFailed, match="read-only"):
                act()
        looker.estop()  # nothing: it only looks
        looker.close()  # and no STOP, though the rig moves
        assert len(campaign.device.received) == before  # not one acting command
        assert campaign.device.model.state is State.MOVING
        campaign.driver.stop()  # the campaign's host: still in step
        assert op.target == (12000, 2000, 4000)
    finally:
        campaign.close()


def test_a_serial_line_is_one_hosts_a_second_open_is_refused_plainly():
    from drivers.serial.link import SerialLink

    rig = start("serial-pty", scale=50.0)
    try:
        second = SerialLink(rig.driver.link.port)  # type: ignore[attr-defined]
        with pytest.raises(TransportClosed, match="open in another program"):
            second.open()
        assert rig.driver.status().state is State.IDLE  # the first host undisturbed
    finally:
        rig.close()

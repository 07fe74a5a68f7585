"""Protocol 2 on the serial wire: the line rules, the sequence rule under drops,
duplicates and replays (a state machine), and the TCP simulator's sessions."""

from __future__ import annotations

import socket
import time

import pytest
from backends import RIG, start, wait_until
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from cts_core.steps import StepTargets
from drivers.messages import Command, Nak, Op, Reply
from drivers.options import SerialOptions
from drivers.serial import codec
from drivers.serial.codec import encode_command, frame
from drivers.serial.crc import crc16
from drivers.serial.firmware import SerialFirmware
from drivers.serial.servers import TcpServer
from drivers.sim.clock import ScaledClock, VirtualClock
from drivers.sim.device import DeviceCore
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams
from drivers.status import CONTROLLER, OBSERVER, State
from drivers.timeouts import IDLE_TIMEOUT_S, LINE_TIMEOUT_S
from drivers.uri import make_driver

NAK_SYNTAX = b"-- NAK SYNTAX*864C\n"
NAK_CRC = b"-- NAK CRC*8C22\n"


def test_the_line_level_naks_have_these_crcs():
    assert frame("-- NAK SYNTAX") == NAK_SYNTAX
    assert frame("-- NAK CRC") == NAK_CRC


def greeted(wall: list[float] | None = None) -> tuple[DeviceCore, SerialFirmware]:
    params = SimParams(initial_mm=(10.0, 0.0, 0.0))
    if wall is None:
        dev = sim_device(RIG, VirtualClock(), params)
    else:
        dev = sim_device(RIG, VirtualClock(), params, wall_s=lambda: wall[0])
    fw = SerialFirmware(dev)
    assert b" ID " in fw.feed(encode_command(0, Command(Op.HELLO)), 0.0)
    return dev, fw


def with_crc(payload: bytes) -> bytes:
    return payload + b"*%04X" % crc16(payload)


HOME_LINE = encode_command(1, Command(Op.HOME))  # b"01 HOME*....\n"
GOOD = HOME_LINE.rstrip(b"\n")
LOWER = GOOD[:-4] + GOOD[-4:].lower()
DAMAGED_LINES = {
    "no star": b"01 HOME\n",
    "short CRC": GOOD[:-1] + b"\n",
    "lower-case CRC": LOWER + b"\n",
    "non-ASCII byte": with_crc(b"01 HOM\xc5") + b"\n",
    "control byte": with_crc(b"01 HOME\x07") + b"\n",
    "111-byte payload": with_crc(b"01 STATUS " + b"x" * 101) + b"\n",
    "115-byte payload": with_crc(b"01 STATUS " + b"x" * 105) + b"\n",
    "121 bytes before LF": b"y" * 121 + b"\n",
    "1000 bytes before LF": b"z" * 1000 + b"\n",
    "two stars": with_crc(b"01 HO*ME") + b"\n",
    "empty payload": b"*FFFF\n",
    "CRC only, good, bad seq word": with_crc(b"1 HOME") + b"\n",
    "unknown-seq command": with_crc(b"-- HOME") + b"\n",
}


@pytest.mark.parametrize("name", list(DAMAGED_LINES))
def test_every_damaged_line_class_is_answered_nak_syntax_once_and_never_executed(name):
    dev, fw = greeted()
    assert fw.feed(DAMAGED_LINES[name], 0.0) == NAK_SYNTAX
    assert dev.received == [] and dev.next_seq == 1


def test_a_wrong_crc_is_nak_crc():
    dev, fw = greeted()
    assert fw.feed(GOOD[:-4] + b"0000\n", 0.0) == NAK_CRC
    assert dev.received == []


def test_good_crc_but_not_a_command_echoes_the_number():
    _, fw = greeted()
    assert fw.feed(frame("07 JUMP"), 0.0) == frame("07 NAK UNKNOWN")
    assert fw.feed(frame("07 MOVE 1 2"), 0.0) == frame("07 NAK SYNTAX")
    assert fw.feed(frame("07 HOME now"), 0.0) == frame("07 NAK SYNTAX")


def test_empty_lines_get_no_answer_and_a_cr_before_the_lf_is_dropped():
    dev, fw = greeted()
    assert fw.feed(b"\n", 0.0) == b""
    assert fw.feed(b"\r\n", 0.0) == b""
    assert fw.feed(GOOD + b"\r\n", 0.0) == frame("01 OK HOME")
    assert dev.next_seq == 2


def test_a_partial_line_times_out_and_never_merges_into_the_next():
    dev, fw = greeted()
    assert fw.feed(GOOD[:5], 0.0) == b""
    assert fw.poll(LINE_TIMEOUT_S * 0.5) == b""
    assert fw.feed(GOOD[5:8], LINE_TIMEOUT_S * 0.9) == b""  # each byte restarts the timer
    assert fw.poll(LINE_TIMEOUT_S * 1.8) == b""
    assert fw.poll(LINE_TIMEOUT_S * 2.0) == NAK_SYNTAX
    assert fw.feed(GOOD[8:] + b"\n", 1.0) == NAK_SYNTAX  # the rest alone: not a frame
    assert fw.feed(GOOD + b"\n", 1.0) == frame("01 OK HOME")  # the whole line again
    # A line that arrives after a silence is judged on its own.
    assert fw.feed(GOOD[:5], 2.0) == b""
    assert fw.feed(GOOD[5:] + b"\n", 2.5) == NAK_SYNTAX + NAK_CRC  # the timeout, then "ME*CCCC"
    assert dev.received == [Command(Op.HOME)]


def test_replies_name_the_command_and_hello_gives_next_and_role():
    _, fw = greeted()
    ident = codec.decode_answer(fw.feed(frame("00 HELLO"), 0.0).rstrip(b"\n"))
    assert ident.op is Op.HELLO and ident.reply.identity is not None
    assert (ident.reply.identity.next_seq, ident.reply.identity.role) == (1, CONTROLLER)
    assert fw.feed(frame("01 HB"), 0.0) == frame("01 OK HB")
    assert fw.feed(frame("01 MOVE 0 0 0"), 0.0) == frame("01 NAK NOT_REFERENCED MOVE")
    assert fw.feed(frame("01 MOVE 0 0 0"), 0.0) == frame("01 NAK NOT_REFERENCED MOVE")
    assert fw.feed(frame("01 HOME"), 0.0) == frame("01 NAK STALE HOME")
    late = codec.decode_answer(frame("05 OK HB").rstrip(b"\n"))
    assert late.answers(5, Op.HEARTBEAT) and not late.answers(5, Op.MOVE)


def test_which_lines_feed_the_watchdog():
    wall = [0.0]
    dev, fw = greeted(wall)
    for n, line in enumerate(
        [frame("05 JUMP"), frame("05 MOVE x"), frame("09 HOME"), frame("01 STATUS")]
    ):
        wall[0] = 1.0 * (n + 1)  # within the idle timeout: connection 0 stays controller
        fw.feed(line, wall[0])
        assert dev.watchdog_fed_s == wall[0], line  # passed its CRC: fed (any answer)
    for line in [b"01 HOME\n", GOOD[:-4] + b"0000\n", b"\x18"]:
        wall[0] += 1.0
        fw.feed(line, wall[0])
        assert dev.watchdog_fed_s == 4.0, line  # damaged, or the e-stop byte: not fed
    observer = SerialFirmware(dev, connection=9)
    observer.feed(frame("00 HELLO") + frame("00 STATUS") + frame("01 HB"), wall[0])
    assert dev.watchdog_fed_s == 4.0


# --- the state machine: nothing but a fresh valid MOVE ever starts a move ----------------

TARGETS = st.tuples(st.integers(0, 30000), st.integers(-5000, 5000), st.integers(-5000, 5000))
ACTING_OPS = st.sampled_from([Op.HOME, Op.STOP, Op.RESET])
LOST = st.sampled_from([False, False, False, True])  # a command lost on the way, 1 in 4


class SequenceMachine(RuleBasedStateMachine):
    """A host that sends fresh commands, loses them and their replies, resends them,
    replays any old line in any order, e-stops and lets time pass, with an observer
    beside it, and falls silent past the idle timeout; the device (DeviceCore +
    SerialFirmware) starts a move only for a MOVE that carried NEXT from the
    controller, and a line after 5 s of its silence finds the role gone."""

    def __init__(self) -> None:
        super().__init__()
        clock = VirtualClock()
        self.wall = 0.0
        self.device = sim_device(
            RIG, clock, SimParams(initial_mm=(10.0, 0.0, 0.0)), wall_s=lambda: self.wall
        )
        self.controller = True  # the model's: does connection 0 hold the role?
        self.heard = 0.0  # when the device last heard connection 0
        self.fw = SerialFirmware(self.device)
        self.observer = SerialFirmware(self.device, connection=5)
        self.next = 1
        self.history: list[tuple[int, Command]] = []
        self.expected_moves = 0
        self.fw.feed(encode_command(0, Command(Op.HELLO)), 0.0)
        self.observer.feed(encode_command(0, Command(Op.HELLO)), 0.0)
        self._deliver(1, Command(Op.HOME))  # referenced, so fresh MOVEs can start
        self.time_passes(1.0)

    def _hear(self) -> None:
        """A line of connection 0 passing its CRC arrives now."""
        if self.controller and self.wall - self.heard > IDLE_TIMEOUT_S:
            self.controller = False  # 5 s of silence: the role is gone
        self.heard = self.wall

    def _deliver(self, seq: int, command: Command) -> bytes:
        before = len(self.device.model.moves_started)
        self._hear()
        fresh = seq == self.next and self.controller
        out = self.fw.feed(encode_command(seq, command), 0.0)
        if not self.controller and out:
            assert out == frame(f"{seq:02X} NAK CONTROLLER {codec.VERBS[command.op]}")
        started = len(self.device.model.moves_started) - before
        if fresh:
            self.next = (self.next + 1) % 256
        if started:
            assert fresh and command.op is Op.MOVE, (seq, command, out)
            self.expected_moves += 1
        if fresh and command.op is Op.MOVE and out.startswith(b"%02X OK MOVE" % seq):
            assert started == 1
        return out

    @rule(steps=TARGETS, lost=LOST)
    def fresh_move(self, steps: tuple[int, int, int], lost: bool) -> None:
        command = Command(Op.MOVE, steps)
        self.history.append((self.next, command))
        if not lost:  # a command lost on the way never reaches the device
            self._deliver(self.next, command)

    @rule(op=ACTING_OPS, lost=LOST)
    def fresh_other(self, op: Op, lost: bool) -> None:
        self.history.append((self.next, Command(op)))
        if not lost:
            self._deliver(self.next, Command(op))

    @precondition(lambda self: self.history)
    @rule(data=st.data())
    def replay(self, data: st.DataObject) -> None:
        """A duplicate of the last, or any older line (stale, reordered)."""
        seq, command = data.draw(st.sampled_from(self.history))
        self._deliver(seq, command)

    @rule(seq=st.integers(0, 255), steps=TARGETS)
    def observers_move(self, seq: int, steps: tuple[int, int, int]) -> None:
        before = len(self.device.model.moves_started)
        out = self.observer.feed(encode_command(seq, Command(Op.MOVE, steps)), 0.0)
        assert out in (b"", frame(f"{seq:02X} NAK CONTROLLER MOVE"))  # b"": a lost reply
        assert len(self.device.model.moves_started) == before

    @rule()
    def lose_the_next_reply(self) -> None:
        self.device.link_faults.drop_replies += 1  # executed, but the host never hears

    @rule()
    def estop(self) -> None:
        self.fw.feed(b"\x18", 0.0)

    @rule(seconds=st.sampled_from([1.0, 4.9, 5.5, 30.0]))
    def silence(self, seconds: float) -> None:
        """The host says nothing for a while (wall time: the idle timeout's)."""
        self.wall += seconds

    @rule()
    def hello_again(self) -> None:
        self._hear()
        self.controller = True  # the role was free or ours: the observer never asks again
        out = self.fw.feed(encode_command(0, Command(Op.HELLO)), 0.0)
        if out:  # else its reply was lost
            ident = codec.decode_answer(out.rstrip(b"\n")).reply.identity
            assert ident is not None and ident.next_seq == self.next

    @rule(seconds=st.sampled_from([0.01, 0.5, 5.0]))
    def time_passes(self, seconds: float) -> None:
        self.device.model.clock.sleep(seconds)
        self.device.tick()

    @invariant()
    def only_fresh_moves_started(self) -> None:
        assert len(self.device.model.moves_started) == self.expected_moves


TestSequenceMachine = SequenceMachine.TestCase
# A third of the profile's examples (dev: 33, ci: 100), 30 steps each: a few seconds.
TestSequenceMachine.settings = settings(
    max_examples=max(10, settings().max_examples // 3), stateful_step_count=30, deadline=None
)


# --- lost replies and replays end to end ---------------------------------------------------


def test_a_lost_ok_is_recovered_through_last_without_a_double_move():
    rigged = start("serial-pty")
    try:
        # The link held from before the fault to the MOVE's ack: no heartbeat goes between
        # them to take the lost reply (on a loaded machine this thread can be held up for
        # longer than a heartbeat period right here).
        with rigged.driver.holding_link():
            mark = len(rigged.sent)
            rigged.device.link_faults.drop_replies = 1
            op = rigged.driver.move_to(StepTargets(8000, 0, 0))
        # Asked before any resend. (LAST says it was taken; were the STATUS's reply late
        # on a loaded machine, the resend would be a duplicate: answered, never redone.)
        assert rigged.ops_since(mark)[:2] == [Op.MOVE, Op.STATUS]
        op.wait(timeout_s=30)
        assert rigged.device.model.moves_started == [(8000, 0, 0)]
    finally:
        rigged.close()


# --- TCP: every connection served at once ---------------------------------------------------


class Raw:
    """A raw TCP client speaking lines by hand."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.buf = b""

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def line(self) -> bytes:
        while b"\n" not in self.buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise EOFError("closed")
            self.buf += chunk
        line, _, self.buf = self.buf.partition(b"\n")
        return line + b"\n"

    def ask(self, payload: str) -> bytes:
        self.send(frame(payload))
        return self.line()

    def closed_within(self, timeout_s: float) -> bool:
        self.sock.settimeout(timeout_s)
        try:
            while True:
                if not self.sock.recv(4096):
                    return True
        except (TimeoutError, OSError):
            return False

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def tcp():
    device = sim_device(
        RIG, ScaledClock(200.0), SimParams(initial_mm=(10.0, 0.0, 0.0)), heartbeat_timeout_s=3.0
    )
    server = TcpServer(device, 0, idle_timeout_s=0.3).start()
    yield device, server
    server.close()


def identity_of(line: bytes):
    ident = codec.decode_answer(line.rstrip(b"\n")).reply.identity
    assert ident is not None
    return ident


def test_a_second_clients_move_is_refused_and_never_runs_later(tcp):
    device, server = tcp
    a, b = Raw(server.port), Raw(server.port)
    try:
        assert identity_of(a.ask("00 HELLO")).role == CONTROLLER
        assert a.ask("01 HOME") == frame("01 OK HOME")
        wait_until(lambda: device.model.state is State.IDLE, what="homed")
        ident = identity_of(b.ask("00 HELLO"))
        assert (ident.role, ident.next_seq) == (OBSERVER, 2)
        assert b.ask("02 MOVE 20000 0 0") == frame("02 NAK CONTROLLER MOVE")
        assert b.ask("02 HB") == frame("02 NAK CONTROLLER HB")
        assert b" ST IDLE " in b.ask("02 STATUS")
        a.close()  # the controller leaves: the refused MOVE must not run now
        wait_until(lambda: server.connections == 1, what="controller gone")
        assert identity_of(b.ask("00 HELLO")).role == CONTROLLER  # a new HELLO takes over
        assert b.ask("02 MOVE 20000 0 0") == frame("02 OK MOVE")  # only now, fresh
        assert device.model.moves_started == [(20000, 0, 0)]
        assert b.ask("02 MOVE 20000 0 0") == frame("02 OK MOVE")  # a duplicate
        assert len(device.model.moves_started) == 1
    finally:
        a.close()
        b.close()


def test_an_observers_estop_byte_acts_at_once(tcp):
    device, server = tcp
    a, b = Raw(server.port), Raw(server.port)
    try:
        a.ask("00 HELLO")
        b.ask("00 HELLO")
        b.send(b"\x18")
        assert b.line() == frame("-- ESTOP")
        assert device.model.state is State.ESTOP
        assert a.ask("01 RESET") == frame("01 OK RESET")  # the controller carries on
    finally:
        a.close()
        b.close()


def test_an_idle_connection_is_closed_and_releases_the_controller(tcp):
    device, server = tcp
    a = Raw(server.port)
    silent = Raw(server.port)
    try:
        a.ask("00 HELLO")
        t0 = time.monotonic()
        assert silent.closed_within(5.0)
        assert a.closed_within(5.0)  # the controller too, once silent
        assert time.monotonic() - t0 < 3.0
        assert device.controller is None
        c = Raw(server.port)
        assert identity_of(c.ask("00 HELLO")).role == CONTROLLER
        c.close()
    finally:
        a.close()
        silent.close()


def test_a_host_keeps_the_role_with_its_heartbeat_and_replays_of_its_session_are_stale(tcp):
    device, server = tcp
    spec = f"serial:socket://127.0.0.1:{server.port}"
    driver = make_driver(
        spec, RIG, options=SerialOptions(reply_timeout_s=0.2, heartbeat_period_s=0.05)
    )
    driver.connect()
    driver.home().wait(timeout_s=10)
    time.sleep(0.6)  # twice the idle timeout: the heartbeat keeps the connection
    driver.move_to(StepTargets(3000, 0, 0)).wait(timeout_s=30)
    driver.close()
    wait_until(lambda: server.connections == 0, what="host gone")
    replay = Raw(server.port)
    try:
        assert identity_of(replay.ask("00 HELLO")).next_seq == 3
        assert replay.ask("02 MOVE 3000 0 0") == frame("02 OK MOVE")  # its stored reply
        assert replay.ask("01 HOME") == frame("01 NAK STALE HOME")
        assert device.model.moves_started == [(3000, 0, 0)]
    finally:
        replay.close()


def test_stale_reply_never_taken_for_another_command():
    reply = codec.decode_answer(frame("03 OK MOVE").rstrip(b"\n"))
    assert not reply.answers(3, Op.STOP)
    nak = codec.decode_answer(frame("03 NAK SYNTAX").rstrip(b"\n"))
    assert nak.answers(3, Op.STOP)  # a line that was not a command: whoever waits on 03
    assert codec.decode_reply(frame("-- NAK CRC").rstrip(b"\n")) == (None, Reply(nak=Nak.CRC))

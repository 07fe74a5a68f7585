"""Protocol 2 on CAN, frame by frame against the firmware simulator (`CanFirmware` over
the shared `DeviceCore`): stale and delayed move pairs never move the rig, the pair
timeout, lone MoveB duplicates, the e-stop frames, and the one heartbeat."""

from __future__ import annotations

from dataclasses import dataclass, field

import can
import pytest

from cts_core.steps import StepTargets
from drivers.can.codec import (
    ReplyAssembler,
    decode,
    encode,
    encode_command,
    estop_frame,
)
from drivers.can.firmware import CanFirmware
from drivers.messages import Command, Nak, Op, Reply
from drivers.sim.clock import VirtualClock
from drivers.sim.device import DeviceCore
from drivers.sim.model import RigModel, SimParams
from drivers.status import Fault, State
from drivers.timeouts import PAIR_TIMEOUT_S
from schemas.rig import load_rig

RIG = load_rig("ttp")
FAR = (40000, 2000, -3000)  # a move of many seconds of rig time


@dataclass
class Bench:
    """A CAN firmware with its clocks in the test's hands: `rig` (motion) and `wall_s`
    (watchdog, pair timeout); the host's side is `send`."""

    firmware: CanFirmware
    device: DeviceCore
    clock: VirtualClock
    wall: list[float] = field(default_factory=lambda: [0.0])
    next_seq: int = 1

    @property
    def model(self) -> RigModel:
        return self.device.model

    def wall_advance(self, seconds: float) -> None:
        self.wall[0] += seconds
        self.device.tick()

    def feed(self, frames: list[can.Message]) -> list[can.Message]:
        out: list[can.Message] = []
        for frame in frames:
            out += self.firmware.feed(frame, self.wall[0])
        return out

    def send(self, seq: int, command: Command) -> Reply | None:
        """One exchange's frames in; the reply they got (None: no complete reply)."""
        assembler = ReplyAssembler(seq, command.op)
        reply = None
        for frame in self.feed(encode_command(seq, command)):
            reply = assembler.feed(frame) or reply
        return reply

    def act(self, command: Command) -> Reply | None:
        """A fresh acting command at NEXT, as a conforming host sends it."""
        reply = self.send(self.next_seq, command)
        assert reply is not None and reply.nak not in (Nak.STALE, Nak.CONTROLLER), reply
        self.next_seq = (self.next_seq + 1) % 256
        return reply

    def status(self):
        reply = self.send(self.next_seq, Command(Op.STATUS))
        assert reply is not None and reply.status is not None
        return reply.status

    def settle(self) -> None:
        """Let the rig finish what it is doing (rig time only: the watchdog sees nothing)."""
        self.clock.sleep(1000.0)
        self.device.tick()


def bench(heartbeat_timeout_s: float | None = 0.5, home: bool = True) -> Bench:
    clock = VirtualClock()
    wall = [0.0]
    model = RigModel(RIG, clock, SimParams(initial_mm=(10.0, 0.0, 0.0)))
    device = DeviceCore(model, heartbeat_timeout_s=heartbeat_timeout_s, wall_s=lambda: wall[0])
    b = Bench(CanFirmware(device), device, clock, wall)
    hello = b.send(0, Command(Op.HELLO))
    assert hello is not None and hello.identity is not None
    assert hello.identity.protocol_version == 2
    b.next_seq = hello.identity.next_seq
    if home:
        assert b.act(Command(Op.HOME)) == Reply()
        b.settle()
        assert b.status().state is State.IDLE
    return b


def move(target=FAR) -> Command:
    return Command(Op.MOVE, target)


# --- stale pairs never move the rig ------------------------------------------------------


def _stale_pairs(b: Bench) -> list[list[can.Message]]:
    """The frames of every move pair an old or confused host could deliver late: this
    session's earlier moves, and numbers that are neither NEXT nor N."""
    n = (b.next_seq - 1) % 256
    return [
        encode_command(seq, move(target))
        for seq in {n, (n - 1) % 256, (n - 5) % 256, (n + 2) % 256}
        for target in (FAR, (1000, 0, 0))
    ]


def _assert_no_move_from(b: Bench, pairs: list[list[can.Message]]) -> None:
    before = list(b.model.moves_started)
    state = b.model.state
    for pair in pairs:
        b.feed(pair)
    assert b.model.moves_started == before
    if state is not State.MOVING:
        assert b.model.state is state


@pytest.mark.parametrize(
    "point", ["before", "during", "after", "after-stop", "after-estop", "after-hello"]
)
def test_stale_pairs_at_every_point_of_a_move_s_life_never_move_the_rig(point):
    b = bench()
    if point == "before":
        _assert_no_move_from(b, _stale_pairs(b))
        return
    b.act(move())
    assert len(b.model.moves_started) == 1
    if point == "during":
        _assert_no_move_from(b, _stale_pairs(b))
        assert b.model.state is State.MOVING
        return
    if point == "after":
        b.settle()
    elif point == "after-stop":
        b.act(Command(Op.STOP))
        b.settle()
    elif point == "after-estop":
        b.feed([estop_frame()])
        b.act(Command(Op.RESET))
        b.act(Command(Op.HOME))
        b.settle()
    elif point == "after-hello":
        b.settle()
        assert b.send(0, Command(Op.HELLO)).identity.next_seq == b.next_seq  # type: ignore[union-attr]
    assert b.model.state is State.IDLE
    _assert_no_move_from(b, _stale_pairs(b))


def test_a_new_session_cannot_replay_the_last_one():
    b = bench()
    old = encode_command(b.next_seq, move((1000, 0, 0)))
    b.feed(old)
    b.settle()
    hello = b.send(0, Command(Op.HELLO))
    assert hello is not None and hello.identity is not None
    assert hello.identity.next_seq == (b.next_seq + 1) % 256  # N survives HELLO
    replies = [decode(f)[1] for f in b.feed(old)]
    assert len(b.model.moves_started) == 1
    assert [r["Ack_Result"] for r in replies] == [0]  # a duplicate: the stored OK, no move


def test_a_stale_pair_is_answered_stale_echoing_seq_and_opcode():
    b = bench()
    seq = (b.next_seq + 7) % 256
    (ack,) = b.feed(encode_command(seq, move()))
    assert decode(ack) == (
        "CTS_Ack",
        {"Ack_Seq": seq, "Ack_Opcode": 5, "Ack_Result": int(Nak.STALE), "Ack_Crc": ack.data[7]},
    )


# --- lost answers --------------------------------------------------------------------------


def test_a_lost_ack_is_recovered_through_last_without_a_second_move():
    b = bench()
    seq = b.next_seq
    b.feed(encode_command(seq, move()))  # the Ack is lost on the way
    st = b.status()  # the host asks before resending, with the same number
    assert st.last_seq == seq and st.state is State.MOVING
    assert b.send(seq, move()) == Reply()  # a resend anyway is the stored OK
    assert len(b.model.moves_started) == 1


def test_a_resent_move_after_an_e_stop_gets_estop_never_the_stored_ok():
    b = bench()
    seq = b.next_seq
    b.act(move())
    b.feed([estop_frame()])
    assert b.send(seq, move()) == Reply(nak=Nak.ESTOP)
    assert b.feed([encode_command(seq, move())[1]]) and b.send(seq, move()).nak is Nak.ESTOP  # type: ignore[union-attr]
    assert len(b.model.moves_started) == 1


# --- the pair rule ---------------------------------------------------------------------------


@pytest.mark.parametrize("gap_s", [0.0, PAIR_TIMEOUT_S - 0.001])
def test_a_move_b_within_the_pair_timeout_completes_its_move_a(gap_s):
    b = bench()
    a, second = encode_command(b.next_seq, move())
    assert b.feed([a]) == []
    b.wall_advance(gap_s)
    assert [decode(f)[1]["Ack_Result"] for f in b.feed([second])] == [0]
    assert len(b.model.moves_started) == 1


def test_a_move_a_older_than_the_pair_timeout_is_not_completed():
    b = bench()
    a, second = encode_command(b.next_seq, move())
    b.feed([a])
    b.wall_advance(PAIR_TIMEOUT_S + 0.001)
    (ack,) = b.feed([second])
    assert decode(ack)[1]["Ack_Result"] == Nak.SEQUENCE
    assert b.model.moves_started == []
    assert b.send(b.next_seq, move()) == Reply()  # the host's resend of both halves
    assert len(b.model.moves_started) == 1


@pytest.mark.parametrize(
    "between",
    [
        lambda seq: encode_command(seq, Command(Op.HEARTBEAT)),
        lambda seq: encode_command(seq, Command(Op.STATUS)),
        lambda seq: [encode_command(seq, move((1000, 0, 0)))[0]],  # another MoveA
        lambda seq: [estop_frame()],
    ],
    ids=["heartbeat", "status", "move-a", "estop"],
)
def test_any_other_frame_drops_a_held_move_a(between):
    b = bench()
    seq = b.next_seq
    a, second = encode_command(seq, move())
    b.feed([a, *between(seq)])
    b.feed([second])
    assert FAR not in b.model.moves_started


def test_a_damaged_frame_neither_completes_nor_drops_a_held_move_a():
    b = bench()
    a, second = encode_command(b.next_seq, move())
    damaged = can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False)
    b.feed([a, damaged, second])
    assert b.model.moves_started == [FAR]


def test_move_b_alone_for_the_last_move_is_its_duplicate():
    b = bench()
    seq = b.next_seq
    b.act(move())
    only_b = encode_command(seq, move())[1]
    assert [decode(f)[1]["Ack_Result"] for f in b.feed([only_b])] == [0]  # the stored OK
    other_b = encode("CTS_MoveB", {"MoveB_Seq": seq, "MoveB_DYM": 5})
    assert [decode(f)[1]["Ack_Result"] for f in b.feed([other_b])] == [Nak.SEQUENCE]
    b.feed([estop_frame()])
    assert [decode(f)[1]["Ack_Result"] for f in b.feed([only_b])] == [Nak.ESTOP]
    assert len(b.model.moves_started) == 1


def test_move_b_alone_for_a_fresh_number_is_sequence():
    b = bench()
    only_b = encode_command(b.next_seq, move())[1]
    assert next(decode(f)[1] for f in b.feed([only_b]))["Ack_Result"] == Nak.SEQUENCE
    assert b.model.moves_started == []
    assert b.device.next_seq == b.next_seq  # N unchanged


def test_move_in_a_command_frame_is_unknown():
    b = bench()
    frame = encode("CTS_Command", {"Cmd_Seq": b.next_seq, "Cmd_Opcode": int(Op.MOVE)})
    assert [decode(f)[1]["Ack_Result"] for f in b.feed([frame])] == [Nak.UNKNOWN]


# --- e-stop frames -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "frame",
    [
        can.Message(arbitration_id=1, is_remote_frame=True, dlc=0, is_extended_id=False),
        can.Message(arbitration_id=1, is_remote_frame=True, dlc=8, is_extended_id=False),
        *(
            can.Message(arbitration_id=1, data=bytes([0xA5] * n), is_extended_id=False)
            for n in range(9)
        ),
    ],
    ids=lambda f: f"{'rtr' if f.is_remote_frame else 'data'}-{f.dlc}",
)
def test_any_standard_frame_on_identifier_1_is_the_e_stop(frame):
    b = bench()
    b.act(move())
    assert b.feed([frame]) == []
    assert b.model.state is State.ESTOP and b.model.fault is Fault.ESTOP


@pytest.mark.parametrize("remote", [False, True])
def test_an_extended_identifier_1_is_not_an_e_stop(remote):
    b = bench()
    b.act(move())
    frame = can.Message(
        arbitration_id=1,
        data=b"" if remote else b"\x01",
        is_extended_id=True,
        is_remote_frame=remote,
    )
    assert b.feed([frame]) == []
    assert b.model.state is State.MOVING


# --- the one heartbeat -------------------------------------------------------------------------


def _old_heartbeat(seq: int) -> can.Message:
    """Frame 0x100 of protocol 1 (Hb_Seq, CRC): retired."""
    from drivers.can.crc import crc8

    data = bytearray(8)
    data[0] = seq
    data[7] = crc8((0x100).to_bytes(2, "big") + bytes(data[:7]))
    return can.Message(arbitration_id=0x100, data=bytes(data), is_extended_id=False)


def test_frame_0x100_no_longer_feeds_the_watchdog():
    b = bench()
    b.act(move())
    for _ in range(8):  # 800 ms of 0x100 every 100 ms: the watchdog (500 ms) expires
        assert b.feed([_old_heartbeat(b.next_seq)]) == []
        b.wall_advance(0.1)
    assert b.model.fault is Fault.HEARTBEAT


def test_the_heartbeat_command_feeds_the_watchdog_and_echoes_opcode_2():
    b = bench()
    b.act(move())
    for _ in range(8):
        (ack,) = b.feed(encode_command(b.next_seq, Command(Op.HEARTBEAT)))
        assert decode(ack)[1]["Ack_Opcode"] == 2 and decode(ack)[1]["Ack_Result"] == 0
        b.wall_advance(0.1)
    assert b.model.state is State.MOVING


def test_a_held_move_a_feeds_the_watchdog():
    b = bench()
    b.act(move())
    for _ in range(8):
        b.feed([encode_command(b.next_seq, move())[0]])  # never completed
        b.wall_advance(0.1)
    assert b.model.state is State.MOVING
    assert len(b.model.moves_started) == 1


def test_before_hello_the_bus_is_not_the_controller():
    clock = VirtualClock()
    device = DeviceCore(RigModel(RIG, clock, SimParams()), heartbeat_timeout_s=0.5)
    fw = CanFirmware(device)
    (ack,) = fw.feed(encode_command(1, Command(Op.HOME))[0], 0.0)
    assert decode(ack)[1]["Ack_Result"] == Nak.CONTROLLER
    assert device.model.state is State.UNREFERENCED


def test_a_heartbeat_timeout_ident_cannot_carry_is_refused():
    device = DeviceCore(RigModel(RIG, VirtualClock(), SimParams()), heartbeat_timeout_s=3.0)
    with pytest.raises(ValueError, match="cannot be announced on CAN"):
        CanFirmware(device)


# --- the host over a bus ---------------------------------------------------------------------


def test_the_host_recovers_a_lost_move_ack_through_last_without_resending():
    from backends import start

    rigged = start("can", reply_timeout_s=0.1)
    try:
        # The link held from before the fault to the MOVE's ack: no heartbeat goes between
        # them to take the lost Ack (this thread can be held up that long on a loaded machine).
        with rigged.driver.holding_link():
            rigged.device.link_faults.drop_replies = 1  # the MOVE's Ack
            mark = len(rigged.sent)
            rigged.driver.move_to(StepTargets(*FAR))
        assert rigged.ops_since(mark)[:2] == [Op.MOVE, Op.STATUS]  # asked, not resent
        assert rigged.ops_since(mark).count(Op.MOVE) == 1
        assert rigged.device.model.moves_started == [FAR]
    finally:
        rigged.close()


def test_a_protocol_1_ident_decodes_as_protocol_1_so_the_host_refuses_it():
    # v1 Ident: Id_HeartbeatTimeout was 16 bits of ms at bytes 5-6 (500 = F4 01).
    data = bytearray([0, 1, 1, 0, 0, 0xF4, 0x01, 0])
    from drivers.can.crc import crc8

    data[7] = crc8((0x186).to_bytes(2, "big") + bytes(data[:7]))
    frame = can.Message(arbitration_id=0x186, data=bytes(data), is_extended_id=False)
    reply = ReplyAssembler(0, Op.HELLO).feed(frame)
    assert reply is not None and reply.identity is not None
    assert reply.identity.protocol_version == 1  # HostDriver.connect refuses anything but 2

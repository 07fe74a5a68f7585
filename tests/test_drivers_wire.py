"""The serial and CAN protocols: CRC test vectors, codec round trips, the DBC, and the
whole stack end to end through real pyserial (pty, TCP) and python-can's virtual bus."""

import pytest
from backends import RIG, WIRED, start

from cts_core.steps import StepTargets
from drivers.can import codec as can_codec
from drivers.can.crc import crc8
from drivers.messages import ACK, Command, FrameError, Nak, Op, Reply
from drivers.serial import codec as serial_codec
from drivers.serial.crc import crc16
from drivers.serial.firmware import SerialFirmware
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_device
from drivers.status import Fault, Identity, PotCounts, State, Status, Switches

STATUS = Status(
    state=State.MOVING,
    steps=StepTargets(6277, -4352, -6446),
    pot_counts=PotCounts(4000, 32000, 65535),
    switches=Switches(dyf_max=True, presence=True),
    fault=Fault.NONE,
    fault_axis="dyf",
    last_seq=0xA7,
    time_s=0.0,
)
ALL_COMMANDS = [Command(op) for op in Op if op is not Op.MOVE] + [
    Command(Op.MOVE, (6277, -4352, -6446))
]


def test_crc_test_vectors():
    assert crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE
    assert crc8(b"123456789") == 0x4B  # CRC-8/SAE-J1850


def test_serial_frame_matches_the_documented_example():
    assert serial_codec.encode_command(0x2A, Command(Op.MOVE, (6277, -4352, -6446))) == (
        b"2A MOVE 6277 -4352 -6446*%04X\n" % crc16(b"2A MOVE 6277 -4352 -6446")
    )


@pytest.mark.parametrize("command", ALL_COMMANDS)
def test_serial_commands_round_trip(command):
    assert serial_codec.decode_command(serial_codec.encode_command(7, command)) == (7, command)


@pytest.mark.parametrize(
    "reply",
    [
        ACK,
        Reply(nak=Nak.BUSY),
        Reply(status=STATUS),
        Reply(identity=Identity("a", "1.2.3", 1, 0.5)),
    ],
)
def test_serial_replies_round_trip(reply):
    assert serial_codec.decode_reply(serial_codec.encode_reply(0xFE, reply)) == (0xFE, reply)


def test_serial_firmware_naks_a_damaged_line_and_never_executes_it():
    device = sim_device(RIG, VirtualClock())
    fw = SerialFirmware(device)
    fw.feed(serial_codec.encode_command(0, Command(Op.HELLO)))
    good = serial_codec.encode_command(1, Command(Op.HOME))
    damaged = good.replace(b"HOME", b"HOMF")
    assert fw.feed(damaged) == serial_codec.encode_reply(None, Reply(nak=Nak.CRC))
    assert device.received == []
    assert fw.feed(good) == serial_codec.encode_reply(1, ACK, Op.HOME) == b"01 OK HOME*67DA\n"


def test_serial_e_stop_byte_acts_inside_a_line_and_the_line_survives():
    device = sim_device(RIG, VirtualClock())
    fw = SerialFirmware(device)
    line = serial_codec.encode_command(3, Command(Op.STATUS))
    out = fw.feed(line[:5] + b"\x18" + line[5:])
    assert device.model.state is State.ESTOP
    notice, reply = out.split(b"\n")[:2]
    assert notice + b"\n" == serial_codec.encode_estop_notice()
    _, decoded = serial_codec.decode_reply(reply)
    assert decoded.status is not None and decoded.status.state is State.ESTOP


def test_dbc_puts_the_e_stop_on_the_highest_priority_identifier():
    ids = [m.frame_id for m in can_codec.dbc().messages]
    assert can_codec.estop_id() == min(ids) == 0x001
    assert can_codec.DBC_PATH.name == "cts.dbc"


@pytest.mark.parametrize("command", ALL_COMMANDS)
def test_can_commands_round_trip(command):
    assembler = can_codec.CommandAssembler()
    results = [assembler.feed(f, 0.0) for f in can_codec.encode_command(9, command)]
    assert results[-1] == (9, int(command.op), command)


@pytest.mark.parametrize("reply", [ACK, Reply(nak=Nak.RANGE), Reply(status=STATUS)])
def test_can_replies_round_trip(reply):
    assembler = can_codec.ReplyAssembler(0x11, Op.STATUS)
    results = [assembler.feed(f) for f in can_codec.encode_reply(0x11, int(Op.STATUS), reply)]
    assert results[-1] == reply and all(r is None for r in results[:-1])


def test_can_frame_with_a_bad_crc_is_refused():
    frame = can_codec.encode_command(1, Command(Op.HOME))[0]
    frame.data[7] ^= 0xFF
    with pytest.raises(can_codec.FrameError) as info:
        can_codec.decode(frame)
    assert info.value.crc


@pytest.fixture(params=WIRED)
def wired(request):
    rigged = start(request.param, initial_mm=(12.5, -3.0, 4.0))
    yield rigged
    rigged.close()


def test_end_to_end_handshake_home_move_status(wired):
    drv = wired.driver
    assert drv.identity is not None and drv.identity.protocol_version == 2
    assert drv.identity.heartbeat_timeout_s == 2.5
    st = drv.status()
    assert st.state is State.IDLE
    assert st.steps_mm(RIG) == pytest.approx((12.5, -3.0, 4.0), abs=0.01)  # homed on the pots
    final = drv.move_to(StepTargets(10000, 2000, -3000)).wait(timeout_s=60)
    assert final.steps_mm(RIG) == (50.0, 10.0, -15.0)
    assert final.pot_mm(RIG) == pytest.approx((50.0, 10.0, -15.0), abs=0.03)
    assert final.last_seq >= 0
    assert wired.ops_sent()[:2] == [Op.HELLO, Op.HOME]  # the handshake, then homing
    moves = [c for c in wired.sent if c.op is Op.MOVE]
    assert moves == [Command(Op.MOVE, (10000, 2000, -3000))]


@pytest.mark.parametrize("kind", WIRED)
def test_end_to_end_stop_and_e_stop_mid_move(kind):
    # 20 times real time: the move lasts about 2 s, so the stop comes mid-way however late
    # this thread gets to it (at 200 times it lasts 0.2 s, a stall of this thread long).
    wired = start(kind, scale=20.0, initial_mm=(12.5, -3.0, 4.0))
    try:
        drv = wired.driver
        op = drv.move_to(StepTargets(40000, 0, 0))
        while drv.status().steps.dx_steps < 3000:
            drv.sleep(0.002)
        st = drv.stop()
        assert st.state is State.IDLE and 3000 <= st.steps.dx_steps < 40000
        with pytest.raises(Exception, match="short of its target"):
            op.wait(timeout_s=10)
        drv.move_to(StepTargets(40000, 0, 0))
        drv.estop()
        assert drv.status().state is State.ESTOP
        assert not wired.device.model.moving
    finally:
        wired.close()


def test_device_refusal_reaches_the_host_as_command_refused(wired):
    from drivers.errors import CommandRefused

    wired.device.model.presence = True
    with pytest.raises(CommandRefused) as info:
        wired.driver.move_to(StepTargets(4000, 0, 0))
    assert info.value.code == "SWITCH"
    assert wired.device.model.moves_started == []


def test_both_codecs_raise_the_one_frame_error():
    assert serial_codec.FrameError is can_codec.FrameError is FrameError
    with pytest.raises(FrameError) as info:
        serial_codec.decode_reply(b"01 OK*0000")
    assert info.value.crc and info.value.nak is Nak.CRC

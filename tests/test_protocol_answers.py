"""Every answer docs/serial-protocol.md and docs/can-protocol.md give to what a firmware
author asked (issue 24's "What the pages leave open"), against the firmware simulators:
`SerialFirmware` and `CanFirmware` over the shared `DeviceCore`, with their clocks in
the test's hands."""

from __future__ import annotations

import pytest
from backends import RIG
from firmware_sim_support import LineClient

from drivers.can.codec import ReplyAssembler, decode, encode, encode_command, estop_frame
from drivers.can.firmware import CanFirmware
from drivers.messages import Command, Nak, Op
from drivers.serial.codec import encode_command as serial_command
from drivers.serial.codec import frame
from drivers.serial.firmware import SerialFirmware
from drivers.serial.servers import TcpServer
from drivers.sim.clock import VirtualClock
from drivers.sim.device import DeviceCore
from drivers.sim.local import sim_device
from drivers.sim.model import SimParams
from drivers.status import Fault, State
from drivers.timeouts import IDLE_TIMEOUT_S, LINE_TIMEOUT_S, PAIR_TIMEOUT_S

NAK_SYNTAX = frame("-- NAK SYNTAX")


class Wall:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def a_device(wall: Wall, heartbeat_timeout_s: float | None = 0.5) -> DeviceCore:
    params = SimParams(initial_mm=(10.0, 0.0, 0.0))
    return sim_device(
        RIG, VirtualClock(), params, heartbeat_timeout_s=heartbeat_timeout_s, wall_s=wall
    )


def serial(heartbeat_timeout_s: float | None = 0.5) -> tuple[DeviceCore, SerialFirmware, Wall]:
    wall = Wall()
    dev = a_device(wall, heartbeat_timeout_s)
    fw = SerialFirmware(dev, clock=wall)
    assert b"CONTROLLER" in fw.feed(frame("00 HELLO"), 0.0)
    return dev, fw, wall


def ask(fw: SerialFirmware, payload: str, now_s: float = 0.0) -> bytes:
    return fw.feed(frame(payload), now_s)


def settle(dev: DeviceCore, seconds: float = 100.0) -> None:
    dev.model.clock.sleep(seconds)
    dev.tick()


# --- serial line rules ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("payload", "answer"),
    [
        ("07", "07 NAK SYNTAX"),  # a number and no verb
        ("07  HOME", "07 NAK SYNTAX"),  # two spaces
        ("07 HOME ", "07 NAK SYNTAX"),  # a trailing space
        ("07 MOVE 1  2 3", "07 NAK SYNTAX"),
        (" 07 HOME", "-- NAK SYNTAX"),  # a leading space: the first word is empty
        ("07 JUMP", "07 NAK UNKNOWN"),
    ],
)
def test_words_are_separated_by_exactly_one_space(payload, answer):
    dev, fw, _ = serial()
    assert ask(fw, payload) == frame(answer)
    assert dev.received == []


def test_the_page_s_number_without_a_verb():
    assert frame("07") == b"07*5E2E\n"


def test_a_lone_cr_then_silence_is_a_partial_line_that_times_out():
    _dev, fw, _ = serial()
    assert fw.feed(b"\r", 1.0) == b""
    assert fw.poll(1.0 + LINE_TIMEOUT_S * 0.9) == b""
    assert fw.poll(1.0 + LINE_TIMEOUT_S * 1.1) == NAK_SYNTAX


def test_the_e_stop_byte_inside_a_partial_line_does_not_restart_its_timer():
    dev, fw, _ = serial()
    assert fw.feed(b"01 HO", 1.0) == b""
    assert fw.feed(b"\x18", 1.0 + LINE_TIMEOUT_S * 0.9) == frame("-- ESTOP")
    assert fw.poll(1.0 + LINE_TIMEOUT_S * 1.05) == NAK_SYNTAX  # timed from "01 HO"
    assert dev.model.state is State.ESTOP


def test_a_second_e_stop_byte_in_estop_is_acted_on_and_noticed_again():
    dev, fw, _ = serial()
    assert fw.feed(b"\x18") == frame("-- ESTOP")
    assert fw.feed(b"\x18") == frame("-- ESTOP")
    assert dev.model.state is State.ESTOP and dev.model.fault is Fault.ESTOP


def test_an_observers_malformed_line_gets_the_line_rules_not_controller():
    dev, _fw, _ = serial()
    observer = SerialFirmware(dev, connection=5)
    assert b" OBSERVER*" in ask(observer, "00 HELLO")
    assert ask(observer, "03 MOVE 1 2") == frame("03 NAK SYNTAX")
    assert ask(observer, "03 JUMP") == frame("03 NAK UNKNOWN")
    assert observer.feed(b"03 HOME*0000\n", 0.0) == frame("-- NAK CRC")
    assert ask(observer, "03 HOME") == frame("03 NAK CONTROLLER HOME")  # well-formed: its role


def test_the_estop_notice_goes_to_the_sending_connection_only():
    device = sim_device(RIG, VirtualClock(), SimParams(initial_mm=(10.0, 0.0, 0.0)))
    with TcpServer(device, 0, idle_timeout_s=5.0) as server:
        url = f"socket://127.0.0.1:{server.port}"
        controller, other = LineClient(url), LineClient(url)
        try:
            controller.send(frame("00 HELLO"))
            assert " CONTROLLER*" in controller.lines(1)[0]
            other.send(frame("00 HELLO"))
            assert " OBSERVER*" in other.lines(1)[0]
            other.send(b"\x18")
            assert other.lines(1) == ["-- ESTOP*B417"]
            # The controller's next line is the answer to its own question, no notice first.
            controller.send(frame("01 STATUS"))
            assert controller.lines(1)[0].startswith("01 ST ESTOP ")
        finally:
            controller.close()
            other.close()


# --- the idle timeout, on a serial line and on CAN ---------------------------------------


def test_a_serial_line_silent_for_the_idle_timeout_loses_the_controller_role():
    dev, fw, wall = serial()
    wall.t = IDLE_TIMEOUT_S - 0.1
    assert ask(fw, "01 STATUS", wall.t).startswith(b"01 ST ")  # keeps it
    fw.feed(b"\x18", wall.t)  # the e-stop byte does not count
    fw.feed(b"01 HOME*0000\n", wall.t)  # nor a damaged line
    wall.t += IDLE_TIMEOUT_S + 0.1
    assert ask(fw, "01 RESET", wall.t) == frame("01 NAK CONTROLLER RESET")
    assert dev.model.state is State.ESTOP  # never executed
    assert b"CONTROLLER" in ask(fw, "00 HELLO", wall.t)  # HELLO takes it again
    assert ask(fw, "01 RESET", wall.t) == frame("01 OK RESET")


def can_bench(heartbeat_timeout_s: float | None = 0.5) -> tuple[DeviceCore, CanFirmware, Wall]:
    wall = Wall()
    dev = a_device(wall, heartbeat_timeout_s)
    fw = CanFirmware(dev)
    assert decode(fw.feed(encode_command(0, Command(Op.HELLO))[0], 0.0)[0])[0] == "CTS_Ident"
    return dev, fw, wall


def ack(frames) -> int:
    (only,) = frames
    return decode(only)[1]["Ack_Result"]


@pytest.mark.parametrize("silence_s", [6.5, 18.0])
def test_the_can_bus_silent_for_the_idle_timeout_loses_the_controller_role(silence_s):
    """Issue 24 #4: HOME after 6.5 s and after 18 s of silence was executed."""
    dev, fw, wall = can_bench()
    wall.t = silence_s
    fw.feed(estop_frame(), wall.t)  # the e-stop does not count as a valid frame
    wall.t += 0.01
    assert ack(fw.feed(encode_command(1, Command(Op.HOME))[0], wall.t)) == Nak.CONTROLLER
    assert dev.model.state is State.ESTOP


def test_any_valid_can_frame_keeps_the_role_and_a_damaged_one_does_not():
    _dev, fw, wall = can_bench()
    for step, frames in enumerate(
        [
            encode_command(1, Command(Op.STATUS)),
            [encode_command(1, Command(Op.MOVE, (0, 0, 0)))[0]],  # a held MoveA
            [encode("CTS_Command", {"Cmd_Seq": 1, "Cmd_Opcode": 99})],  # UNKNOWN: valid
        ]
    ):
        wall.t = (step + 1) * (IDLE_TIMEOUT_S - 0.5)
        for f in frames:
            fw.feed(f, wall.t)
    wall.t += IDLE_TIMEOUT_S - 0.5
    assert ack(fw.feed(encode_command(1, Command(Op.HOME))[0], wall.t)) == 0  # still ours
    damaged = encode_command(1, Command(Op.STATUS))[0]
    damaged.data[7] ^= 0xFF
    wall.t += IDLE_TIMEOUT_S - 0.5
    fw.feed(damaged, wall.t)
    wall.t += 1.0
    assert ack(fw.feed(encode_command(2, Command(Op.STOP))[0], wall.t)) == Nak.CONTROLLER


# --- CAN: before HELLO, the pair timer, Id_Seq, no watchdog ---------------------------------


def test_before_hello_the_frame_level_answers_come_first():
    wall = Wall()
    dev = a_device(wall)
    fw = CanFirmware(dev)
    only_b = encode_command(1, Command(Op.MOVE, (0, 0, 0)))[1]
    assert ack(fw.feed(only_b, 0.0)) == Nak.SEQUENCE
    unknown = encode("CTS_Command", {"Cmd_Seq": 1, "Cmd_Opcode": 42})
    assert ack(fw.feed(unknown, 0.0)) == Nak.UNKNOWN
    assert ack(fw.feed(encode_command(1, Command(Op.HEARTBEAT))[0], 0.0)) == Nak.CONTROLLER
    status = fw.feed(encode_command(1, Command(Op.STATUS))[0], 0.0)
    assert next(decode(f)[0] for f in status) == "CTS_Status"  # STATUS: answered


def test_exactly_the_pair_timeout_still_completes_a_move_pair():
    dev, fw, _wall = can_bench()
    fw.feed(encode_command(1, Command(Op.HOME))[0], 0.0)
    settle(dev)
    a, b = encode_command(2, Command(Op.MOVE, (3000, 0, 0)))
    fw.feed(a, 0.0)
    assert ack(fw.feed(b, PAIR_TIMEOUT_S)) == 0  # measured between the two arrivals
    assert dev.model.moves_started == [(3000, 0, 0)]


def test_ident_echoes_the_hellos_seq():
    _, fw, _ = can_bench()
    (ident,) = fw.feed(encode_command(0x5A, Command(Op.HELLO))[0], 0.0)
    assert decode(ident)[1]["Id_Seq"] == 0x5A


def test_a_device_without_watchdog_announces_0_and_the_host_reads_none():
    _, fw, _ = can_bench(heartbeat_timeout_s=None)
    (ident,) = fw.feed(encode_command(1, Command(Op.HELLO))[0], 0.0)
    assert decode(ident)[1]["Id_HeartbeatTimeout"] == 0
    reply = ReplyAssembler(1, Op.HELLO).feed(ident)
    assert reply is not None and reply.identity is not None
    assert reply.identity.heartbeat_timeout_s is None


# --- both wires: the fault axis, the step counts, the stop, the state table --------------


@pytest.mark.parametrize("fault", ["estop", "heartbeat", "presence"])
def test_no_mover_is_blamed_for_an_estop_a_heartbeat_or_the_presence_sensor(fault):
    dev, fw, wall = serial()
    ask(fw, "01 HOME")
    settle(dev)
    ask(fw, "02 MOVE 40000 2000 -3000", wall.t)
    if fault == "estop":
        fw.feed(b"\x18")
    elif fault == "presence":
        dev.model.presence = True
        dev.tick()
    else:
        wall.t += 1.0
        dev.tick()
        settle(dev, 10.0)
    status = dev.status()
    assert status.state in (State.ESTOP, State.FAULT) and status.fault_axis is None
    assert status.fault.name == fault.upper()


def test_step_counts_are_0_at_power_up_and_kept_after_reset_from_estop():
    dev, fw, _ = serial()
    assert ask(fw, "01 STATUS").startswith(b"01 ST UNREFERENCED 0 0 0 ")
    ask(fw, "01 HOME")
    settle(dev)
    ask(fw, "02 MOVE 3000 100 -100")
    settle(dev)
    fw.feed(b"\x18")
    assert ask(fw, "03 RESET") == frame("03 OK RESET")
    assert ask(fw, "02 STATUS").startswith(b"02 ST UNREFERENCED 3000 100 -100 ")


def cruising() -> tuple[DeviceCore, SerialFirmware, Wall]:
    """A device 2 s into a move of dx only, 10 -> 60 mm: at the 5 mm/s limit since 0.25 s."""
    dev, fw, wall = serial()
    ask(fw, "01 HOME")
    settle(dev)
    ask(fw, "02 MOVE 12000 0 0")
    dev.model.clock.sleep(2.0)
    dev.tick()
    return dev, fw, wall


def test_a_stop_decelerates_at_the_moves_own_acceleration():
    dev, fw, _ = cruising()
    at_stop = dev.status().steps.dx_steps
    assert ask(fw, "03 STOP") == frame("03 OK STOP")
    settle(dev)
    axis = RIG.axes.dx
    v2_2a_steps = axis.max_speed_mm_s**2 / (2 * axis.max_accel_mm_s2) * axis.steps_per_mm
    assert dev.status().steps.dx_steps - at_stop == pytest.approx(v2_2a_steps, abs=2)


def test_a_watchdog_expiry_while_stopping_after_a_stop_changes_nothing():
    dev, fw, wall = cruising()
    ask(fw, "03 STOP")
    wall.t += 1.0  # the host falls silent past the watchdog while stopping
    dev.tick()
    assert dev.model.state is State.STOPPING
    settle(dev)
    status = dev.status()
    assert status.state is State.IDLE and status.fault is Fault.NONE


def test_an_acting_00_is_stale_at_power_up():
    _dev, fw, _ = serial()
    assert ask(fw, "00 HOME") == frame("00 NAK STALE HOME")
    assert ask(fw, "01 HOME") == frame("01 OK HOME")


def test_a_move_received_just_before_the_e_stop_is_halted_and_none_runs_after():
    dev, fw, _ = can_bench()
    fw.feed(encode_command(1, Command(Op.HOME))[0], 0.0)
    settle(dev)
    a, b = encode_command(2, Command(Op.MOVE, (40000, 0, 0)))
    assert ack(fw.feed(a, 1.0) + fw.feed(b, 1.0)) == 0  # received before the e-stop
    fw.feed(estop_frame(), 1.0)
    assert dev.model.state is State.ESTOP and not dev.model.moving
    a, b = encode_command(3, Command(Op.MOVE, (1000, 0, 0)))
    fw.feed(a, 1.0)
    fw.feed(estop_frame(), 1.0)  # drops the held MoveA: its MoveB is lone
    assert ack(fw.feed(b, 1.0)) == Nak.SEQUENCE
    assert ack(fw.feed(a, 1.0) + fw.feed(b, 1.0)) == Nak.ESTOP  # after it: refused
    assert dev.model.moves_started == [(40000, 0, 0)]


def test_serial_lines_before_the_e_stop_byte_are_handled_first():
    dev, fw, _ = serial()
    ask(fw, "01 HOME")
    settle(dev)
    out = fw.feed(serial_command(2, Command(Op.MOVE, (40000, 0, 0))) + b"\x18")
    assert out == frame("02 OK MOVE") + frame("-- ESTOP")
    assert ask(fw, "03 MOVE 1000 0 0") == frame("03 NAK ESTOP MOVE")
    assert dev.model.moves_started == [(40000, 0, 0)]

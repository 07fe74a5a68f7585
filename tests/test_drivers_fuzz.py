"""Both decoders and both firmware front ends fed random and truncated bytes:
they never crash and nothing ever moves."""

import can
from hypothesis import assume, given
from hypothesis import strategies as st

from cts_core.steps import StepTargets
from drivers.can import codec as can_codec
from drivers.can.firmware import CanFirmware
from drivers.messages import Command, Op, Reply
from drivers.serial import codec as serial_codec
from drivers.serial.firmware import SerialFirmware
from drivers.sim.clock import VirtualClock
from drivers.sim.local import sim_device
from drivers.status import Fault, PotCounts, State, Status, Switches
from schemas.rig import load_rig

RIG = load_rig("ttp")
VALID_LINES = [
    serial_codec.encode_command(5, Command(Op.MOVE, (1000, 200, -300))),
    serial_codec.encode_reply(
        5,
        Reply(
            status=Status(
                State.IDLE,
                StepTargets(1, 2, 3),
                PotCounts(1, 2, 3),
                Switches(),
                Fault.NONE,
                None,
                4,
                0.0,
            )
        ),
    ),
]
HOST_IDS = [m.frame_id for m in can_codec.dbc().messages if m.frame_id < 0x180 and m.frame_id != 1]


def referenced_device():
    device = sim_device(RIG, VirtualClock())
    device.handle(0, Command(Op.HELLO))
    device.handle(device.next_seq, Command(Op.HOME))
    device.model.clock.sleep(1.0)
    device.tick()
    assert device.model.state is State.IDLE
    return device


def _valid_line(line: bytes) -> bool:
    try:
        serial_codec.decode_command(line.replace(b"\x18", b""))
    except serial_codec.FrameError:
        return False
    return True


def truncations(valid: list[bytes]):
    """Strictly shorter than the frame (its newline aside): never a whole frame."""
    return st.sampled_from([v.rstrip(b"\n") for v in valid]).flatmap(
        lambda line: st.integers(0, len(line) - 1).map(lambda n: line[:n])
    )


@given(st.one_of(st.binary(max_size=200), truncations(VALID_LINES)))
def test_serial_decoders_raise_only_frame_errors(data):
    for decode in (serial_codec.decode_command, serial_codec.decode_reply):
        try:
            decode(data)
        except serial_codec.FrameError:
            pass


@given(st.lists(st.one_of(st.binary(max_size=80), truncations(VALID_LINES[:1])), max_size=12))
def test_serial_firmware_never_moves_on_garbage(chunks):
    # Hypothesis mines constants, so it may replay a whole valid frame: that is not garbage.
    assume(not any(_valid_line(line) for c in chunks for line in c.split(b"\n")))
    device = referenced_device()
    fw = SerialFirmware(device)
    for chunk in chunks:
        out = fw.feed(chunk + b"\n")
        assert isinstance(out, bytes)
    assert device.model.moves_started == []
    assert device.model.state in (State.IDLE, State.ESTOP, State.REFERENCING)


frames = st.builds(
    lambda i, data: can.Message(arbitration_id=i, data=data, is_extended_id=False),
    st.one_of(st.sampled_from([*HOST_IDS, 0x181, 0x182, 0x185]), st.integers(2, 0x7FF)),
    st.binary(max_size=8),
)


@given(frames)
def test_can_decoders_raise_only_frame_errors(frame):
    try:
        can_codec.decode(frame)
    except can_codec.FrameError:
        pass
    try:
        can_codec.CommandAssembler().feed(frame, 0.0)
    except can_codec.FrameError:
        pass
    try:
        can_codec.ReplyAssembler(frame.data[0] if frame.data else 0, Op.STATUS).feed(frame)
    except can_codec.FrameError:
        pass


def _truncated_move_frames():
    valid = can_codec.encode_command(3, Command(Op.MOVE, (1000, 200, -300)))
    return st.sampled_from(valid).flatmap(
        lambda f: st.integers(0, 7).map(
            lambda n: can.Message(arbitration_id=f.arbitration_id, data=bytes(f.data)[:n])
        )
    )


@given(st.lists(st.one_of(frames, _truncated_move_frames()), max_size=20))
def test_can_firmware_never_moves_on_garbage(batch):
    device = referenced_device()
    fw = CanFirmware(device)
    for frame in batch:
        assert isinstance(fw.feed(frame), list)
    assert device.model.moves_started == []

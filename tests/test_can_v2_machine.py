"""A random walk over CAN protocol 2: fresh commands, dropped halves and replies,
duplicates, delayed and stale pairs, e-stops, handshakes and time passing, fed to
`CanFirmware` + `DeviceCore`. The checks, after every frame: the rig starts a move only
on a fresh valid pair (a MoveB completing the MoveA just before it, within 50 ms, with
Seq == NEXT), and the device's N is the one the sequence rule gives."""

from __future__ import annotations

import can
from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from drivers.can.codec import decode, encode_command, estop_frame
from drivers.can.firmware import CanFirmware
from drivers.messages import Command, Op
from drivers.sim.clock import VirtualClock
from drivers.sim.device import DeviceCore
from drivers.sim.model import RigModel, SimParams
from drivers.timeouts import IDLE_TIMEOUT_S, PAIR_TIMEOUT_S
from schemas.rig import load_rig

RIG = load_rig("ttp")
ACTING_OPCODES = {int(op) for op in (Op.HOME, Op.STOP, Op.RESET)}
targets = st.tuples(
    st.integers(-10000, 60000), st.integers(-20000, 20000), st.integers(-20000, 20000)
)
simple = st.sampled_from([Op.HOME, Op.STOP, Op.RESET, Op.STATUS, Op.HEARTBEAT])


class CanProtocol(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.clock = VirtualClock()
        self.wall = 0.0
        model = RigModel(RIG, self.clock, SimParams(initial_mm=(10.0, 0.0, 0.0)))
        self.device = DeviceCore(model, wall_s=lambda: self.wall, idle_timeout_s=IDLE_TIMEOUT_S)
        self.controller = False  # the model's: is the bus the controller? (HELLO makes it)
        self.heard = 0.0  # when the device last heard a valid frame
        self.firmware = CanFirmware(self.device)
        self.n = 0  # the oracle's N: the Seq of the last acting command accepted
        self.sent: list[list[can.Message]] = []  # every exchange's frames, for replays
        self.previous: tuple[can.Message, float] | None = None  # the last valid host frame
        self.feed([encode_command(0, Command(Op.HELLO))[0]])
        self.exchange(encode_command(1, Command(Op.HOME)))  # referenced: moves can start
        self.clock.sleep(1.0)

    # --- the wire, checked frame by frame --------------------------------------------

    def feed(self, frames: list[can.Message]) -> None:
        for frame in frames:
            moves = len(self.device.model.moves_started)
            self.firmware.feed(frame, self.wall)
            started = self.device.model.moves_started[moves:]
            fresh = self._oracle(frame)
            if started:
                assert fresh is not None and fresh.op is Op.MOVE, f"a move on {frame}"
                assert started == [fresh.target]

    def _oracle(self, frame: can.Message) -> Command | None:
        """The sequence and pair rules, independently: the fresh acting command this frame
        completes, if any (and N moved on by it)."""
        previous, self.previous = self.previous, None
        if frame.arbitration_id == 1 and not frame.is_extended_id:
            return None  # the e-stop also drops a held MoveA
        try:
            name, s = decode(frame)
        except ValueError:
            self.previous = previous  # invalid: neither completes nor drops a MoveA
            return None
        self.previous = (frame, self.wall)
        if self.controller and self.wall - self.heard > IDLE_TIMEOUT_S:
            self.controller = False  # 5 s without a valid frame: the role is gone
        self.heard = self.wall
        if name == "CTS_Command" and s["Cmd_Opcode"] == int(Op.HELLO):
            self.controller = True
        seq = next(v for k, v in s.items() if k.endswith("_Seq"))
        if seq != (self.n + 1) % 256 or not self.controller:
            return None
        if name == "CTS_Command" and s["Cmd_Opcode"] in ACTING_OPCODES:
            self.n = seq
            return Command(Op(s["Cmd_Opcode"]))
        if name == "CTS_MoveB" and previous is not None:
            first, at = previous
            a_name, a = decode(first)
            if a_name == "CTS_MoveA" and a["MoveA_Seq"] == seq:
                if self.wall - at <= PAIR_TIMEOUT_S:
                    self.n = seq
                    return Command(Op.MOVE, (a["MoveA_DX"], a["MoveA_DYF"], s["MoveB_DYM"]))
        return None

    def exchange(self, frames: list[can.Message]) -> None:
        self.sent.append(frames)
        self.feed(frames)

    @property
    def next_seq(self) -> int:
        return (self.n + 1) % 256

    # --- what a host (or a confused network) does ------------------------------------

    @rule(goal=targets)
    def fresh_move(self, goal):
        self.exchange(encode_command(self.next_seq, Command(Op.MOVE, goal)))

    @rule(op=simple)
    def fresh_command(self, op):
        self.exchange(encode_command(self.next_seq, Command(op)))

    @rule(goal=targets, half=st.sampled_from([0, 1]))
    def fresh_move_with_a_half_lost(self, goal, half):
        frames = encode_command(self.next_seq, Command(Op.MOVE, goal))
        self.sent.append(frames)
        self.feed([frames[half]])

    @rule(goal=targets, gap_s=st.floats(0.0, 0.2))
    def fresh_move_delayed_between_halves(self, goal, gap_s):
        a, b = encode_command(self.next_seq, Command(Op.MOVE, goal))
        self.sent.append([a, b])
        self.feed([a])
        self.wall += gap_s
        self.feed([b])

    @precondition(lambda self: self.sent)
    @rule(data=st.data(), part=st.sampled_from(["all", "first", "last"]))
    def replay(self, data, part):
        """A duplicate (the last exchange) or a stale one (any earlier), whole or in part."""
        frames = data.draw(st.sampled_from(self.sent))
        self.feed({"all": frames, "first": frames[:1], "last": frames[-1:]}[part])

    @rule(seq=st.integers(0, 255), op=simple, goal=targets, is_move=st.booleans())
    def any_number(self, seq, op, goal, is_move):
        command = Command(Op.MOVE, goal) if is_move else Command(op)
        self.exchange(encode_command(seq, command))

    @rule()
    def estop(self):
        self.feed([estop_frame()])

    @rule()
    def hello(self):
        self.feed(encode_command(0, Command(Op.HELLO)))

    @rule(wall_s=st.sampled_from([4.9, 5.5, 20.0]))
    def silence(self, wall_s):
        """Nothing on the bus for a while: past 5 s the bus loses the controller role."""
        self.wall += wall_s

    @rule(rig_s=st.floats(0.0, 30.0), wall_s=st.floats(0.0, 0.2))
    def time_passes(self, rig_s, wall_s):
        self.clock.sleep(rig_s)
        self.wall += wall_s
        self.device.tick()

    @invariant()
    def n_follows_the_sequence_rule(self):
        assert self.device.next_seq == self.next_seq


CanProtocol.TestCase.settings = settings(
    max_examples=settings().max_examples // 2, stateful_step_count=30, deadline=None
)
test_can_protocol_v2 = CanProtocol.TestCase

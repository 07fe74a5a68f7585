"""The firmware's logic, independent of the wire: what the device does with each command.

The serial and CAN firmware simulators decode frames into `Command`s and hand
them here; the in-process simulator calls it directly. Preconditions are the
firmware's own (it never trusts the host): stroke limits, reference, switches.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from cts_core.rig import AXIS_NAMES
from cts_core.steps import StepTargets

from ..messages import ACK, Command, Nak, Op, Reply
from ..status import Fault, Identity, State, Status
from .faults import LinkFaults
from .model import RigModel

FIRMWARE_VERSION = "1.0.0"
PROTOCOL_VERSION = 1

# Commands whose effect must not be repeated when a lost ack makes the host resend.
_DEDUPLICATED = (Op.HOME, Op.MOVE, Op.STOP, Op.RESET)


class DeviceCore:
    """One simulated controller: the model, its command handling and its heartbeat watchdog.

    `heartbeat_timeout_s` is wall time (the link is real even when the rig's clock
    is scaled); None disables the watchdog (in-process use).
    """

    def __init__(
        self,
        model: RigModel,
        heartbeat_timeout_s: float | None = None,
        wall_s: Callable[[], float] = time.monotonic,
        name: str = "cts-sim",
    ) -> None:
        self.model = model
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.name = name
        self.link_faults = LinkFaults()
        self.lock = threading.RLock()
        self.received: list[Command] = []  # every command accepted from the wire
        self._wall_s = wall_s
        self._last_heard_s: float | None = None
        self._last: tuple[int, Command, Reply] | None = None
        self._last_ack_seq = -1
        lo = [a.stroke_mm.min * a.steps_per_mm for a in model.rig.axes]
        hi = [a.stroke_mm.max * a.steps_per_mm for a in model.rig.axes]
        self._min_steps = np.ceil(np.array(lo) - 1e-9)
        self._max_steps = np.floor(np.array(hi) + 1e-9)

    @property
    def identity(self) -> Identity:
        return Identity(self.name, FIRMWARE_VERSION, PROTOCOL_VERSION, self.heartbeat_timeout_s)

    def heard(self) -> None:
        """Any valid frame from the host feeds the watchdog."""
        self._last_heard_s = self._wall_s()

    def tick(self) -> None:
        """Called often by the firmware loop: watchdog, presence sensor, the model's events."""
        with self.lock:
            m = self.model
            m.advance()
            if m.presence and m.state in (State.MOVING, State.STOPPING, State.REFERENCING):
                m.halt(Fault.PRESENCE)
            if (
                self.heartbeat_timeout_s is not None
                and self._last_heard_s is not None
                and self._wall_s() - self._last_heard_s > self.heartbeat_timeout_s
                and m.state in (State.MOVING, State.REFERENCING)
            ):
                m.stop(Fault.HEARTBEAT)

    def estop(self) -> None:
        """The real-time e-stop: acted on before anything else, whatever the state."""
        with self.lock:
            self.model.halt(Fault.ESTOP, state=State.ESTOP)

    def status(self) -> Status:
        with self.lock:
            self.tick()
            m = self.model
            return Status(
                state=m.state,
                steps=_targets(m.steps()),
                pot_counts=m.pot_counts(),
                switches=m.switches(),
                fault=m.fault,
                fault_axis=m.fault_axis,
                last_seq=self._last_ack_seq,
                time_s=m.clock.now_s(),
                move_s=m.move_elapsed_s(),
            )

    def handle(self, seq: int, command: Command) -> Reply:
        """Execute one command (sequence number `seq`, 0-255) and return its reply."""
        with self.lock:
            self.heard()
            self.tick()
            last = self._last
            if last is not None and last[0] == seq and last[1] == command:
                return last[2]  # a resend after a lost reply: answer again, do not redo
            self.received.append(command)
            reply = self._execute(command)
            if reply.ok:
                self._last_ack_seq = seq
            if command.op in _DEDUPLICATED:
                self._last = (seq, command, reply)
            if command.op is Op.STATUS:
                reply = Reply(status=self.status())
            return reply

    def _execute(self, command: Command) -> Reply:
        m = self.model
        op = command.op
        if op is Op.HELLO:
            return Reply(identity=self.identity)
        if op in (Op.HEARTBEAT, Op.STATUS):
            return ACK
        if op is Op.STOP:
            if m.state in (State.MOVING, State.STOPPING):
                m.stop()
            return ACK
        if op is Op.RESET:
            if m.state not in (State.FAULT, State.ESTOP):
                return ACK
            if m.presence:
                return Reply(nak=Nak.SWITCH)
            m.clear_fault()
            return ACK
        refusal = self._busy_refusal()
        if refusal is not None:
            return Reply(nak=refusal)
        if op is Op.HOME:
            m.start_reference()
            return ACK
        if op is Op.MOVE and command.target is not None:
            if m.state is State.UNREFERENCED:
                return Reply(nak=Nak.NOT_REFERENCED)
            target = np.array(command.target, dtype=np.float64)
            if np.any(target < self._min_steps) or np.any(target > self._max_steps):
                return Reply(nak=Nak.RANGE)
            if m.presence or self._into_tripped_switch(target):
                return Reply(nak=Nak.SWITCH)
            m.start_move(command.target)
            return ACK
        return Reply(nak=Nak.UNKNOWN)

    def _busy_refusal(self) -> Nak | None:
        state = self.model.state
        if state in (State.MOVING, State.STOPPING, State.REFERENCING):
            return Nak.BUSY
        if state is State.FAULT:
            return Nak.FAULT
        if state is State.ESTOP:
            return Nak.ESTOP
        return None

    def _into_tripped_switch(self, target: np.ndarray) -> bool:
        current = np.array(self.model.steps(), dtype=np.float64)
        switches = self.model.switches()
        for i, name in enumerate(AXIS_NAMES):
            if getattr(switches, f"{name}_min") and target[i] < current[i]:
                return True
            if getattr(switches, f"{name}_max") and target[i] > current[i]:
                return True
        return False


def _targets(steps: tuple[int, int, int]) -> StepTargets:
    return StepTargets(dx_steps=steps[0], dyf_steps=steps[1], dym_steps=steps[2])

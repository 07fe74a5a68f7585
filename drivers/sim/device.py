"""The firmware's logic, independent of the wire: what the device does with each command.

The serial and CAN firmware simulators decode frames into `Command`s and hand
them here; the in-process simulator calls it directly. Preconditions are the
firmware's own (it never trusts the host): stroke limits, reference, switches.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from cts_core.rig import AXIS_NAMES
from cts_core.steps import StepTargets

from ..messages import ACK, ACTING, Command, Nak, Op, Reply
from ..status import CONTROLLER, OBSERVER, Fault, Identity, State, Status
from ..timeouts import IDLE_TIMEOUT_S
from .faults import LinkFaults
from .model import RigModel

FIRMWARE_VERSION = "2.0.0"
PROTOCOL_VERSION = 2

# A stored OK of these is never answered again once the device was e-stopped or faulted.
_MOTION = (Op.HOME, Op.MOVE)
_UPSET_STATES = (State.FAULT, State.ESTOP)


@dataclass
class _Accepted:
    """The last acting command accepted: its number, itself, its reply, and whether the
    device has entered ESTOP or FAULT since (then its OK is never repeated)."""

    seq: int
    command: Command
    reply: Reply
    upset: bool = False


class DeviceCore:
    """One simulated controller: the model, its command handling and its heartbeat watchdog.

    The protocol-2 rules live here, shared by every wire: the sequence rule
    (N, NEXT, LAST, duplicates, stale commands), the controller role per
    connection (`connection` is the wire's connection id; a pty, a serial
    line and a CAN bus are connection 0) and the watchdog. `heartbeat_timeout_s`
    and `idle_timeout_s` are wall time (the link is real even when the rig's
    clock is scaled); None disables them (in-process use).
    """

    def __init__(
        self,
        model: RigModel,
        heartbeat_timeout_s: float | None = None,
        wall_s: Callable[[], float] = time.monotonic,
        name: str = "cts-sim",
        idle_timeout_s: float | None = IDLE_TIMEOUT_S,
    ) -> None:
        self.model = model
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.idle_timeout_s = idle_timeout_s
        self.name = name
        self.link_faults = LinkFaults()
        self.lock = threading.RLock()
        self.received: list[Command] = []  # every acting command executed (fresh)
        self._wall_s = wall_s
        self._last_heard_s: float | None = None  # the controller's last valid frame
        self._heard_s: dict[int, float] = {}  # every connection's last valid frame (or open)
        self._controller: int | None = None
        self._n = 0  # the number of the last acting command accepted (0 at power-up)
        self._accepted: _Accepted | None = None
        self._last_ok = -1  # LAST: the last acting command answered OK, -1 for none
        lo = [a.stroke_mm.min * a.steps_per_mm for a in model.rig.axes]
        hi = [a.stroke_mm.max * a.steps_per_mm for a in model.rig.axes]
        self._min_steps = tuple(math.ceil(v - 1e-9) for v in lo)
        self._max_steps = tuple(math.floor(v + 1e-9) for v in hi)

    @property
    def step_limits(self) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        """The lowest and highest step targets a MOVE may carry (RANGE beyond): each
        mover's stroke in whole steps, rounded inwards."""
        lo, hi = self._min_steps, self._max_steps
        return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])

    # --- sessions ------------------------------------------------------------------------

    @property
    def next_seq(self) -> int:
        """NEXT: the number the next fresh acting command must carry."""
        with self.lock:
            return (self._n + 1) % 256

    @property
    def controller(self) -> int | None:
        """The connection holding the controller role, or None."""
        with self.lock:
            self._expire_controller()
            return self._controller

    def identity_for(self, connection: int = 0) -> Identity:
        """The HELLO reply's identity as `connection` sees it (its role)."""
        with self.lock:
            role = CONTROLLER if self.controller == connection else OBSERVER
            return Identity(
                self.name,
                FIRMWARE_VERSION,
                PROTOCOL_VERSION,
                self.heartbeat_timeout_s,
                next_seq=self.next_seq,
                role=role,
            )

    @property
    def identity(self) -> Identity:
        return self.identity_for(0)

    def connection_opened(self, connection: int) -> None:
        """A new connection (TCP): an observer, its idle time counted from now."""
        with self.lock:
            self._heard_s[connection] = self._wall_s()

    def connection_closed(self, connection: int) -> None:
        """The connection is gone: it releases the controller role if it held it."""
        with self.lock:
            self._heard_s.pop(connection, None)
            if self._controller == connection:
                self._controller = None

    def idle_s(self, connection: int = 0) -> float:
        """Wall seconds since `connection` sent a valid frame (or opened)."""
        with self.lock:
            heard = self._heard_s.get(connection)
            return 0.0 if heard is None else self._wall_s() - heard

    def heard(self, connection: int = 0) -> None:
        """A frame that passed its CRC arrived from `connection`: it is not idle, and if it
        is the controller, the watchdog is fed. The firmware calls this for every such
        frame (a wire-level refusal too); `handle` calls it for decoded commands."""
        with self.lock:
            self._expire_controller()  # a frame after the idle timeout finds the role gone
            now = self._wall_s()
            self._heard_s[connection] = now
            if self._controller == connection:
                self._last_heard_s = now

    @property
    def watchdog_fed_s(self) -> float | None:
        """The wall time (`wall_s`) the controller last fed the watchdog; None before."""
        with self.lock:
            return self._last_heard_s

    def _expire_controller(self) -> None:
        controller = self._controller
        if controller is None or self.idle_timeout_s is None:
            return
        if self.idle_s(controller) > self.idle_timeout_s:
            self._controller = None

    # --- the loop ------------------------------------------------------------------------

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
            self._note_upset()

    def _note_upset(self) -> None:
        accepted = self._accepted
        if accepted is not None and self.model.state in _UPSET_STATES:
            accepted.upset = True

    def estop(self) -> None:
        """The real-time e-stop: acted on before anything else, whatever the state and
        whichever connection sent it."""
        with self.lock:
            self.model.halt(Fault.ESTOP, state=State.ESTOP)
            self._note_upset()

    def status(self) -> Status:
        with self.lock:
            self.tick()
            return self._report()

    def _report(self) -> Status:
        """The status as of the last tick (the move's progress computed once for it all)."""
        m = self.model
        u = m.progress_now()
        carriage = m.carriage_mm(u)
        return Status(
            state=m.state,
            steps=_targets(m.steps(u)),
            pot_counts=m.pot_counts(carriage),
            switches=m.switches(carriage),
            fault=m.fault,
            fault_axis=m.fault_axis,
            last_seq=self._last_ok,
            time_s=m.clock.now_s(),
            move_s=m.move_elapsed_s(),
        )

    # --- commands ------------------------------------------------------------------------

    def handle(self, seq: int, command: Command, connection: int = 0) -> Reply:
        """Answer one decoded command (sequence number `seq`, 0-255) from `connection`."""
        with self.lock:
            op = command.op
            if op is Op.HELLO and self.controller is None:
                self._controller = connection  # the first HELLO takes the role
            self.heard(connection)  # before tick: the frame that feeds the watchdog counts
            self.tick()
            if op is Op.HELLO:
                return Reply(identity=self.identity_for(connection))
            if op is Op.STATUS:
                return Reply(status=self._report())  # ticked just now
            if self.controller != connection:
                return Reply(nak=Nak.CONTROLLER)  # refused now, so never executed later
            if op not in ACTING:
                return ACK  # HEARTBEAT
            return self._sequenced(seq, command)

    def _sequenced(self, seq: int, command: Command) -> Reply:
        """The sequence rule: fresh, duplicate or stale."""
        if seq == (self._n + 1) % 256:
            self.received.append(command)
            reply = self._execute(command)
            self._n = seq
            self._accepted = _Accepted(seq, command, reply)
            if reply.ok:
                self._last_ok = seq
            self._note_upset()
            return reply
        accepted = self._accepted
        if accepted is None or seq != self._n or accepted.command != command:
            return Reply(nak=Nak.STALE)
        if accepted.reply.ok and command.op in _MOTION and accepted.upset:
            # Never the stored OK of a motion the e-stop or a fault has cut short.
            state = self.model.state
            if state is State.ESTOP:
                return Reply(nak=Nak.ESTOP)
            if state is State.FAULT:
                return Reply(nak=Nak.FAULT)
            return Reply(nak=Nak.STALE)
        return accepted.reply

    def _execute(self, command: Command) -> Reply:
        m = self.model
        op = command.op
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
            target = command.target
            lo, hi = self._min_steps, self._max_steps
            if any(not lo[i] <= target[i] <= hi[i] for i in range(3)):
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

    def _into_tripped_switch(self, target: tuple[int, int, int]) -> bool:
        current = self.model.steps()
        switches = self.model.switches()
        for i, name in enumerate(AXIS_NAMES):
            if getattr(switches, f"{name}_min") and target[i] < current[i]:
                return True
            if getattr(switches, f"{name}_max") and target[i] > current[i]:
                return True
        return False


def _targets(steps: tuple[int, int, int]) -> StepTargets:
    return StepTargets(dx_steps=steps[0], dyf_steps=steps[1], dym_steps=steps[2])

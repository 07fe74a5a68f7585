"""The host driver: the one implementation of the Driver API, over any `Link`."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from cts_core.rig import AXIS_NAMES, Rig
from cts_core.steps import StepTargets

from .errors import (
    CommandRefused,
    CorruptLink,
    DeviceFault,
    DriverError,
    DriverFailed,
    DriverTimeout,
    HeartbeatLost,
    InvalidTarget,
    LimitSwitchTripped,
    LinkLost,
    MotionAborted,
    NotController,
    PresenceTripped,
    SequenceOutOfStep,
    Stall,
)
from .link import Link, ProbeResult, ReplyTimeout, TransportClosed
from .messages import ACTING, Command, Nak, Op, Reply
from .operation import Operation
from .status import OBSERVER, Fault, Identity, State, Status, TimeBase, steps_tuple
from .timeouts import POLL_S, STOP_TIMEOUT_S

HOST_PROTOCOL_VERSION = 2
_BEAT_CHECK_S = 0.005  # the heartbeat thread looks again at least this often when due

_NAK_TEXT = {
    "RANGE": "a target is outside the device's stroke limits",
    "NOT_REFERENCED": "the movers are not referenced: run home first",
    "BUSY": "the device is busy (moving or homing): stop first",
    "FAULT": "the device is in fault: reset it first",
    "ESTOP": "the device is e-stopped: reset it first",
    "SWITCH": "a switch is tripped (presence sensor, or a move into a limit switch)",
}


class SharedState:
    """Everything the caller's threads and the heartbeat thread share, behind one lock.

    Every read and every write is one of these methods, each a short critical
    section under `_lock` with no I/O in it, so `HostDriver.estop()` never
    waits for a transaction in progress. (Transactions on the link are
    serialised separately, by the driver's link lock.)

    A link failure is permanent (reconnect). Which error a call raises after
    one depends only on which path saw it first, never on the thread:

    - seen by a call of the Driver API (from any thread): that call raised the
      original typed error; every later call raises DriverFailed;
    - seen first by the heartbeat: it is kept for the caller. The next Driver
      API call raises the original typed error (LinkLost, DriverTimeout,
      CorruptLink), once; every later call raises DriverFailed. The heartbeat
      never takes that report, whatever it runs into afterwards.

    A device fault (or the host's e-stop) latches until `reset_fault()`. A
    `NotController` failure also silences the e-stop (`estop_allowed`).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._link_failure: DriverError | None = None
        self._kept_for_caller = False  # the heartbeat saw the failure; the caller not yet
        self._device_fault: DriverError | None = None
        self._heartbeat_enabled = True

    # --- the link failure --------------------------------------------------------------

    def latch_link_failure(self, error: DriverError, *, by_heartbeat: bool) -> DriverError:
        """Record `error` unless a failure is latched already; returns the error to raise."""
        with self._lock:
            if self._link_failure is None:
                self._link_failure = error
                self._kept_for_caller = by_heartbeat
            return error

    def link_error(self, *, by_heartbeat: bool) -> DriverError | None:
        """None while the link is sound; otherwise the error this call must raise."""
        with self._lock:
            failure = self._link_failure
            if failure is None:
                return None
            if self._kept_for_caller and not by_heartbeat:
                self._kept_for_caller = False
                return failure
        return DriverFailed(f"refused, nothing sent: the link failed earlier: {failure}")

    def link_failed(self) -> bool:
        with self._lock:
            return self._link_failure is not None

    def estop_allowed(self) -> bool:
        """False once the device said another host controls it: its rig is not ours to stop."""
        with self._lock:
            return not isinstance(self._link_failure, NotController)

    # --- the device fault --------------------------------------------------------------

    def latch_device_fault(self, error: DriverError) -> None:
        """Latch `error` unless a device fault is latched already (the first one stays)."""
        with self._lock:
            if self._device_fault is None:
                self._device_fault = error

    def device_fault(self) -> DriverError | None:
        with self._lock:
            return self._device_fault

    def clear_device_fault(self) -> None:
        with self._lock:
            self._device_fault = None

    # --- the heartbeat -----------------------------------------------------------------

    @property
    def heartbeat_enabled(self) -> bool:
        with self._lock:
            return self._heartbeat_enabled

    @heartbeat_enabled.setter
    def heartbeat_enabled(self, enabled: bool) -> None:
        with self._lock:
            self._heartbeat_enabled = enabled


class HostDriver:
    """Connects to a CTS controller through a Link and speaks the Driver API (see base.Driver).

    Threads: the caller may use one driver from several threads; a wired link
    adds the heartbeat thread. Commands go out one at a time (`holding_link`);
    the state they share is one `SharedState`. A link failure the heartbeat
    sees first reaches the caller's next call once, as its original typed
    error; later calls get DriverFailed (see `SharedState`). `estop()` takes
    neither the link's turn nor a long lock: it is sent at once.
    """

    def __init__(self, link: Link, rig: Rig, poll_s: float = POLL_S) -> None:
        self.link = link
        self.rig = rig
        self.poll_s = poll_s
        self.identity: Identity | None = None
        self._io_lock = threading.RLock()  # one transaction on the link at a time
        self._state = SharedState()
        self._closing = threading.Event()
        self._heartbeat: threading.Thread | None = None
        self._read_only = False
        limits = [
            (
                math.ceil(a.stroke_mm.min * a.steps_per_mm - 1e-9),
                math.floor(a.stroke_mm.max * a.steps_per_mm + 1e-9),
            )
            for a in rig.axes
        ]
        self._step_limits = limits

    # --- lifecycle -------------------------------------------------------------------

    def connect(self, read_only: bool = False) -> Identity:
        """Open the link and shake hands; starts the heartbeat the device watches.

        `read_only`: look, never act (`cts status`): an OBSERVER role is accepted (another
        host controls the device, a campaign); only read-only commands are ever sent (no
        heartbeat, no stop at close, no e-stop: nothing of this host's moves)."""
        try:
            self.link.open()
        except TransportClosed as exc:
            raise LinkLost(f"cannot open the link: {exc}") from None
        reply = self._transact(Command(Op.HELLO))
        identity = reply.identity
        if identity is None:
            raise DeviceFault(f"{self.link.name} did not identify itself")
        if identity.protocol_version != HOST_PROTOCOL_VERSION:
            self._refuse_device()
            raise DeviceFault(
                f"{self.link.name} speaks protocol {identity.protocol_version}, "
                f"this host speaks {HOST_PROTOCOL_VERSION}: update the firmware or cts"
            )
        if identity.role == OBSERVER and not read_only:
            self._refuse_device()
            raise DeviceFault(f"another host controls {identity.device}; nothing sent")
        self.identity = identity
        self._read_only = read_only
        if read_only:
            return identity
        if self.link.heartbeat_period_s is not None and self._heartbeat is None:
            self._heartbeat = threading.Thread(
                target=self._heartbeat_loop, name="cts-heartbeat", daemon=True
            )
            self._heartbeat.start()
        return identity

    # --- test hooks (a frozen host, a held link, the latch) -----------------------------

    @property
    def heartbeat_enabled(self) -> bool:
        """False makes the heartbeat thread send nothing: a test's frozen host."""
        return self._state.heartbeat_enabled

    @heartbeat_enabled.setter
    def heartbeat_enabled(self, enabled: bool) -> None:
        self._state.heartbeat_enabled = enabled

    @contextmanager
    def holding_link(self) -> Iterator[None]:
        """Hold the link's turn: no other thread (the heartbeat) sends a command until the
        block ends, while this thread's own calls go through. For tests that arm a fault
        and need the next exchange on the wire to be their own."""
        with self._io_lock:
            yield

    @property
    def read_only(self) -> bool:
        """True when connected to look only (`connect(read_only=True)`)."""
        return self._read_only

    @property
    def link_failed(self) -> bool:
        """True once a link failure is latched (by a call or by the heartbeat)."""
        return self._state.link_failed()

    @property
    def heartbeat_alive(self) -> bool:
        """True while the heartbeat thread runs."""
        return self._heartbeat is not None and self._heartbeat.is_alive()

    def close(self) -> None:
        """Stop a running move, stop the heartbeat, close the link. Never raises."""
        self._closing.set()
        if not self._state.link_failed() and not self._read_only:
            try:
                status = self._transact(Command(Op.STATUS)).status
                if status is not None and status.moving:
                    self._transact(Command(Op.STOP))
            except DriverError:
                pass
        if self._heartbeat is not None:
            self._heartbeat.join(timeout=2.0)
        try:
            self.link.close()
        except Exception:  # closing must never mask the error that led here
            pass

    def __enter__(self) -> HostDriver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- queries -----------------------------------------------------------------------

    def status(self) -> Status:
        """One status report; device faults are data here (see `raise_for_fault`)."""
        with self._io_lock:  # latched in the same turn, so a reset_fault() cannot interleave
            reply = self._transact(Command(Op.STATUS))
            if reply.status is None:
                raise DeviceFault(f"{self.link.name} sent no status")
            status = reply.status
            if status.state in (State.FAULT, State.ESTOP):
                self._state.latch_device_fault(self._fault_error(status))
        return status

    def raise_for_fault(self, status: Status) -> None:
        """Raise the typed error for a status in FAULT or ESTOP; return otherwise."""
        if status.state in (State.FAULT, State.ESTOP):
            raise self._fault_error(status)

    # --- motion ------------------------------------------------------------------------

    def home(self) -> Operation:
        """Reference the step counts on the potentiometers (nothing moves)."""
        with self._io_lock:
            self._refuse_if_failed()
            self._expect_ack(self._transact(Command(Op.HOME)), "home")
        return Operation(self, "home", None)

    def move_to(self, target: StepTargets) -> Operation:
        """Start a synchronised straight-line move to absolute step targets."""
        with self._io_lock:
            self._refuse_if_failed()
            steps = self._checked_target(target)
            self._expect_ack(self._transact(Command(Op.MOVE, steps)), "move")
        return Operation(self, "move", steps)

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> Status:
        """Controlled stop along the path; returns the status once still."""
        self._refuse_if_read_only()
        self._expect_ack(self._transact(Command(Op.STOP)), "stop")
        deadline = self.now_s() + timeout_s
        while True:
            status = self.status()
            if not status.moving:
                return status
            if self.now_s() >= deadline:
                self.estop()
                raise DriverTimeout(f"movers still moving {timeout_s:g} s after stop; e-stopped")
            self.sleep(self.poll_s)

    def estop(self) -> None:
        """Emergency stop: sent at once on the wire's real-time path; latches the driver.

        Sends nothing once the device said another host controls it (NotController):
        that rig is not this host's to stop, and nothing of this host's moves on it.
        """
        if not self._send_estop():
            return
        self._state.latch_device_fault(MotionAborted("emergency stop sent by the host"))

    def reset_fault(self) -> Status:
        """Clear a device fault or e-stop once its cause is gone; returns the new status."""
        self._refuse_if_read_only()
        with self._io_lock:
            self._expect_ack(self._transact(Command(Op.RESET)), "reset")
            self._state.clear_device_fault()
            return self.status()

    # --- time ----------------------------------------------------------------------------

    @property
    def time_base(self) -> TimeBase:
        """Which clock `now_s` is on: the link's (see `drivers.status.TimeBase`)."""
        return self.link.time_base

    def now_s(self) -> float:
        """The driver's clock: rig time for the simulator, wall time for hardware."""
        return self.link.now_s()

    def sleep(self, duration_s: float) -> None:
        """Wait on the driver's clock (instant under `sim:inf`): use it for settle times."""
        self.link.sleep(duration_s)

    # --- internals -----------------------------------------------------------------------

    def _send_estop(self) -> bool:
        """The e-stop on the link, unless this host may not stop the rig: it only looks
        (read-only), or the device said another host controls it. True when sent."""
        if self._read_only or not self._state.estop_allowed():
            return False
        self.link.send_estop()  # first, and without waiting for the link's turn; never raises
        return True

    def _refuse_if_read_only(self) -> None:
        if self._read_only:
            raise DriverFailed("refused, nothing sent: connected read-only (to look, not act)")

    def _refuse_if_failed(self) -> None:
        self._refuse_if_read_only()
        error = self._state.link_error(by_heartbeat=False)
        if error is not None:
            raise error
        failure = self._state.device_fault()
        if failure is not None:
            raise DriverFailed(f"refused, nothing sent: the driver is latched after: {failure}")

    def _checked_target(self, target: StepTargets) -> tuple[int, int, int]:
        try:
            steps = steps_tuple(target)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidTarget(str(exc)) from None
        for name, value, (lo, hi) in zip(AXIS_NAMES, steps, self._step_limits, strict=True):
            if not lo <= value <= hi:
                raise InvalidTarget(
                    f"{name}_steps={value} outside the stroke [{lo}, {hi}] steps; nothing sent"
                )
        return steps

    def _expect_ack(self, reply: Reply, what: str) -> None:
        if reply.nak is not None:
            name = reply.nak.name
            text = _NAK_TEXT.get(name, f"refused ({name})")
            raise CommandRefused(f"{what} refused by the device: {text}", name)

    def _transact(self, command: Command, *, by_heartbeat: bool = False) -> Reply:
        """One command on the link, in turn. `by_heartbeat` only from the heartbeat thread's
        loop: it decides who gets a link failure's report (see `SharedState`)."""
        with self._io_lock:
            # Checked in turn: the link may have failed while this call waited for it.
            error = self._state.link_error(by_heartbeat=by_heartbeat)
            if error is not None:
                raise error
            try:
                reply = self.link.transact(command)
            except TransportClosed as exc:
                lost = LinkLost(f"link to {self.link.name} lost: {exc}")
                raise self._fail(lost, by_heartbeat) from None
            except ReplyTimeout as exc:
                error = self._classify_timeout(command, exc)  # e-stopped already
                raise self._fail(error, by_heartbeat, estop=False) from None
            if reply.nak in (Nak.STALE, Nak.CONTROLLER) and command.op in ACTING | {Op.HEARTBEAT}:
                raise self._out_of_step(command, reply.nak, by_heartbeat)
            return reply

    def _out_of_step(self, command: Command, nak: Nak, by_heartbeat: bool) -> DriverError:
        """The device refused a command for its number or its connection: nothing of it
        was executed and the host cannot go on without a new HELLO (reconnect)."""
        op = command.op.name
        error: DriverError
        if nak is Nak.CONTROLLER:
            # No e-stop: the rig is another host's (or no one's, after 5 s of our silence,
            # longer than the watchdog: nothing of ours still moves on it).
            device = self.identity.device if self.identity else self.link.name
            error = NotController(
                f"{op} refused: another host controls {device}; nothing sent to its rig"
            )
            self._state.latch_link_failure(error, by_heartbeat=by_heartbeat)
            return error
        error = SequenceOutOfStep(
            f"{op} refused: sequence out of step with {self.link.name}"
            + ("; e-stopped" if command.op is Op.STOP else "")
        )
        self._state.latch_link_failure(error, by_heartbeat=by_heartbeat)
        if command.op is Op.STOP:
            self._send_estop()  # the stop was not taken: the movers must still stop
        return error

    def _refuse_device(self) -> None:
        """Close the link after a refused handshake, sending nothing more."""
        self._closing.set()
        try:
            self.link.close()
        except Exception:  # the refusal is the error to report
            pass

    def _classify_timeout(self, command: Command, exc: ReplyTimeout) -> DriverError:
        """After a command's last attempt: the e-stop once, then one HEARTBEAT, once."""
        # Whatever the cause, the host can no longer supervise motion: e-stop first.
        self._send_estop()
        op = command.op.name
        try:  # is the device still there? (not a motion command; one attempt)
            probe = self.link.probe()
        except TransportClosed:
            probe = ProbeResult.SILENT
        damaged = exc.corrupt_frames + (probe is ProbeResult.DAMAGED)
        if damaged:
            return CorruptLink(
                f"{op}: {damaged} exchanges with {self.link.name} arrived damaged (CRC); e-stopped"
            )
        if probe is ProbeResult.SILENT:
            return LinkLost(f"{self.link.name} went silent ({op} unanswered); e-stopped")
        return DriverTimeout(f"{op}: no reply from {self.link.name} after retries; e-stopped")

    def _fail(self, error: DriverError, by_heartbeat: bool, estop: bool = True) -> DriverError:
        """Latch a link failure and e-stop the movers (unless done already); returns the
        error to raise."""
        self._state.latch_link_failure(error, by_heartbeat=by_heartbeat)
        if estop:
            self._send_estop()
        return error

    def _fault_error(self, status: Status) -> DriverError:
        axis = status.fault_axis
        where = f" on {axis}" if axis else ""
        tripped = ", ".join(status.switches.tripped()) or "none"
        fault = status.fault
        if fault is Fault.LIMIT:
            return LimitSwitchTripped(f"limit switch tripped{where} (switches: {tripped})", axis)
        if fault is Fault.PRESENCE:
            return PresenceTripped("presence sensor at the access hole tripped; movers halted")
        if fault is Fault.STALL:
            return Stall(f"mover stalled{where}; movers halted, home again after reset", axis)
        if fault is Fault.HEARTBEAT:
            return HeartbeatLost("the device lost the host's heartbeat and stopped the movers")
        if fault is Fault.ESTOP or status.state is State.ESTOP:
            return MotionAborted("emergency stop; movers halted")
        return DeviceFault(f"device fault {fault.name}{where}", axis)

    def _heartbeat_loop(self) -> None:
        """HEARTBEAT once the link has sent nothing for a period: decided in the link's
        turn, so a heartbeat never follows another command's frames sooner."""
        period = self.link.heartbeat_period_s
        assert period is not None
        wait_s = period / 2
        while not self._closing.wait(wait_s):
            wait_s = period / 2
            if not self._state.heartbeat_enabled or self._state.link_failed():
                continue
            due_s = period - self.link.quiet_for_s()
            if due_s > 0:
                wait_s = max(due_s, _BEAT_CHECK_S)
                continue
            with self._io_lock:
                if not self._state.heartbeat_enabled or self._closing.is_set():
                    continue
                if self.link.quiet_for_s() < period:
                    wait_s = _BEAT_CHECK_S
                    continue  # other traffic fed the device's watchdog meanwhile
                try:
                    self._transact(Command(Op.HEARTBEAT), by_heartbeat=True)
                except DriverError:
                    return  # latched and kept for the caller: its next call raises it

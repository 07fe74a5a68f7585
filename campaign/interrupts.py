"""Ctrl-C and SIGTERM during a campaign: a small state machine (docs/runner.md, "Signals").

Python's own SIGINT handler raises KeyboardInterrupt wherever the main thread
happens to be, even halfway through a log record (the chunk then holds half a
message under a valid CRC) or through the stop command of a first Ctrl-C. So
while a campaign runs, the handlers here only *record* a signal and move the
state machine; the exception it calls for is raised where the runner can take
it safely:

- at a `checkpoint()`: each sample of a move or of settling (the movers are then
  stopped by the runner), and before the session is declared finished;
- at once while the runner `waiting()` for a person or for the device (an
  operator prompt, homing), where nothing is half done;
- never inside `shielded()`: a log write, stopping the movers, deciding, aborting.
  A signal there is delivered when the section ends (at the next checkpoint, or
  at once if the section was inside a wait).

States and transitions (a signal is SIGINT or SIGTERM):

| state | SIGINT | SIGTERM |
|---|---|---|
| `idle` (no campaign: Python's defaults) | KeyboardInterrupt anywhere | default |
| `starting` (planning, before the log exists) | KeyboardInterrupt at once | same |
| `running` | `interrupted`: KeyboardInterrupt (stop, ask) | `aborting`: AbortSignal |
| `interrupted` (stopping and asking) | `aborting`: AbortSignal | `aborting`: AbortSignal |
| `aborting` (abort requested or under way) | ignored | ignored |
| `finishing` (the session is over: log, driver) | ignored | ignored |

`interrupted` goes back to `running` when the operator answers retry or skip
(`handled()`). A command with nobody to ask (`installed(asks=False)`: `cts calibrate
pots`, through `campaign.log.log_command`) goes from `running` to `aborting` at the
first signal. Whatever pair of signals lands wherever, the session ends by
writing its `aborted` (or `finished`) event and the log is closed: the signals
that could have stopped that are ignored by then.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import StrEnum
from types import FrameType
from typing import Any

# A Python signal handler runs in the main thread between two bytecodes: while it changes
# the state nothing else runs, so the machine needs no lock.
# SIGHUP (the terminal closed, the ssh session dropped) is taken as SIGTERM: abort.
_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_NAMES = {
    signal.SIGINT: "Ctrl-C",
    signal.SIGTERM: "SIGTERM",
    signal.SIGHUP: "SIGHUP (the terminal closed)",
}


class State(StrEnum):
    IDLE = "idle"
    STARTING = "starting"
    RUNNING = "running"
    INTERRUPTED = "interrupted"
    ABORTING = "aborting"
    FINISHING = "finishing"


class AbortSignal(BaseException):
    """A second Ctrl-C, or SIGTERM: the campaign aborts (not a KeyboardInterrupt, so that
    nothing mistakes it for a first Ctrl-C and asks the operator)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


@dataclass
class Machine:
    """The process's one signal state (signals are per process); see the module's table."""

    state: State = State.IDLE
    reason: str = ""  # why the campaign aborts, once `aborting` (a signal: its name)
    ignored: int = 0  # signals that arrived while aborting or finishing
    _pending: BaseException | None = None
    _asking: bool = False  # a first Ctrl-C is being handled: stopping, then asking
    _shield: int = 0
    _waiting: int = 0
    _installs: int = 0
    _previous: dict[int, Any] = field(default_factory=dict)
    asks: bool = True  # a first Ctrl-C asks the operator (cts run); False: it stops
    # Set by the command line for a command's run: a log may then only be written under
    # the machine (campaign.log.writer checks it), so that no new command forgets it.
    logs_need_it: bool = False
    logs: list[str] = field(default_factory=list)  # every log created, in order

    # --- the handler: records, and raises only where that is safe -----------------

    def on_signal(self, signum: int, frame: FrameType | None = None) -> None:
        name = _NAMES.get(signal.Signals(signum), signal.Signals(signum).name)
        if self.state is State.STARTING:
            raise KeyboardInterrupt  # nothing is written yet: stop at once
        if self.state in (State.ABORTING, State.FINISHING, State.IDLE):
            self.ignored += 1
            return
        if not self.asks:  # nobody to ask: the first signal stops the command
            self._abort(f"{name}: stopped")
        elif signum == signal.SIGINT and self.state is State.RUNNING:
            self.state = State.INTERRUPTED
            self._pending = KeyboardInterrupt()
        else:
            self._abort("second Ctrl-C" if signum == signal.SIGINT else name)
        if self._waiting and not self._shield:
            self._deliver()

    def _abort(self, reason: str) -> None:
        self.state = State.ABORTING
        self.reason = reason
        self._pending = AbortSignal(reason)

    def _deliver(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            raise pending

    # --- what the runner calls ---------------------------------------------------

    def checkpoint(self) -> None:
        """A safe point: raise the exception a signal called for, if any."""
        if not self._shield:
            self._deliver()

    def shielded(self) -> _Shield:
        """No signal interrupts this block (a log write, a stop): it is delivered after it."""
        return _Shield(self)

    @contextmanager
    def waiting(self) -> Iterator[None]:
        """The runner waits for a person or the device: a signal interrupts it at once."""
        self.checkpoint()
        self._waiting += 1
        try:
            yield
        finally:
            self._waiting -= 1

    def interrupted(self) -> None:
        """A KeyboardInterrupt is being handled (from a signal, or raised by other code):
        stopping and asking, where another Ctrl-C aborts."""
        self._asking = True
        if self.state is State.RUNNING:
            self.state = State.INTERRUPTED

    def handled(self) -> None:
        """The operator answered retry or skip: the next Ctrl-C is a first one again."""
        self._asking = False
        if self.state is State.INTERRUPTED:
            self.state = State.RUNNING
            self._pending = None

    def aborting(self, reason: str) -> None:
        """The session aborts (for whatever reason): later signals are ignored."""
        if self.state is not State.ABORTING:
            self.state = State.ABORTING
            self.reason = self.reason or reason
        self._pending = None

    def abort_reason(self, default: str) -> str:
        """Which signal ended the session ("second Ctrl-C", "SIGTERM", ...) when a
        KeyboardInterrupt or AbortSignal did; the caller says who and where."""
        if self.state is State.ABORTING and self.reason:
            return self.reason
        if self._asking:  # a KeyboardInterrupt while a first one was being handled
            return "second Ctrl-C"
        return default

    def enter(self, state: State) -> None:
        """Enter a phase of `cts run`: `running` once the log is being created, `finishing`
        once the session is over (a signal still pending then has nothing left to stop)."""
        if not self._installs:
            return  # not installed: Python's own handlers rule
        if state is State.FINISHING:
            self._pending = None
        if state is not State.RUNNING or self.state is State.STARTING:
            self.state = state

    # --- installing -----------------------------------------------------------------

    def opening(self, path: object) -> None:
        """A log is about to be created: under the command line, only under the machine."""
        if self.logs_need_it and not self._installs:
            raise RuntimeError(
                f"{path}: a command writes a log without campaign.interrupts: run it under "
                "campaign.log.log_command() (docs/architecture.md)"
            )
        self.logs.append(str(path))

    @contextmanager
    def installed(self, state: State = State.RUNNING, asks: bool = True) -> Iterator[Machine]:
        """The handlers for this block (re-entrant; only in the main thread, where Python
        runs signal handlers; elsewhere the block runs under the handlers it has). With
        `asks` False nobody is asked: the first signal aborts."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        outer = self._installs > 0
        if not outer:
            self._previous = {s: signal.getsignal(s) for s in _SIGNALS}
            self.reason, self.ignored, self._pending = "", 0, None
            self._asking = False
            self.asks = asks
            self.state = state
            for s in _SIGNALS:
                signal.signal(s, self.on_signal)
        self._installs += 1
        try:
            yield self
        finally:
            self._installs -= 1
            if not outer:
                for signum, handler in self._previous.items():
                    signal.signal(signum, handler)
                self.state, self._pending, self._shield, self._waiting = State.IDLE, None, 0, 0
                self.asks = True


class _Shield:
    """`Machine.shielded()`'s block: a class, not a generator, as every log append enters
    one (thirteen a point)."""

    __slots__ = ("_machine",)

    def __init__(self, machine: Machine) -> None:
        self._machine = machine

    def __enter__(self) -> None:
        self._machine._shield += 1

    def __exit__(self, exc_type: type[BaseException] | None, *rest: object) -> None:
        m = self._machine
        m._shield -= 1
        if exc_type is None and m._waiting and not m._shield:
            m._deliver()  # a signal that came inside the block, once outside every one


MACHINE = Machine()
checkpoint = MACHINE.checkpoint
shielded = MACHINE.shielded
waiting = MACHINE.waiting

"""Frames off a python-can bus on a thread of their own, so that every wait on them has
a deadline of ours: an interface's own read may block longer than it is asked to
(python-can's `serial` interface reads with its port's timeout, 0.1 s, whatever the
`timeout` given to `recv`)."""

from __future__ import annotations

import queue
import threading
import time

import can

_RECV_SLICE_S = 0.05  # how long the reader asks each recv to wait; the shutdown's latency


class BusReader:
    """Reads `bus` on a daemon thread into a queue; `get(deadline)` waits until a frame or
    the deadline, and raises the bus's own error (CanError, OSError...) once it failed."""

    def __init__(self, bus: can.BusABC, name: str) -> None:
        self._bus = bus
        self._frames: queue.Queue[can.Message | BaseException] = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._bus.recv(timeout=_RECV_SLICE_S)
            except Exception as exc:  # handed to the reader's caller: the bus failed
                if not self._stop.is_set():
                    self._frames.put(exc)
                return
            if msg is not None:
                self._frames.put(msg)

    def get(self, deadline: float) -> can.Message | None:
        """The next frame, or None once `time.monotonic()` reaches `deadline`; raises the
        bus's own error once it failed."""
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        try:
            item = self._frames.get(timeout=remaining)
        except queue.Empty:
            return None
        if isinstance(item, BaseException):
            self._frames.put(item)  # every later read fails the same way
            raise item
        return item

    def stop(self) -> None:
        """Stop reading (before the bus is shut down); returns once the thread is done."""
        self._stop.set()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)

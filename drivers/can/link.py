"""The host side of the CAN protocol over python-can (`--driver can:INTERFACE:CHANNEL`)."""

from __future__ import annotations

import threading
import time

import can

from cts_core.rig import AXIS_NAMES, Rig

from ..errors import InvalidDriverSpec
from ..link import ReplyTimeout, TransportClosed, WallClock
from ..messages import Command, Nak, Reply
from .codec import (
    POT_LIMIT,
    REPLY_IDS,
    STEPS_LIMIT,
    FrameError,
    ReplyAssembler,
    encode_command,
    estop_frame,
)


def check_rig_fits(rig: Rig) -> None:
    """The CAN frames carry 24-bit step counts and 16-bit potentiometers: refuse rigs beyond."""
    for name, axis in zip(AXIS_NAMES, rig.axes, strict=True):
        steps = max(abs(axis.stroke_mm.min), abs(axis.stroke_mm.max)) * axis.steps_per_mm
        if steps > STEPS_LIMIT:
            raise InvalidDriverSpec(
                f"rig {rig.name}: {name} spans {steps:.0f} steps, beyond the CAN protocol's "
                f"24-bit step fields (±{STEPS_LIMIT}); use the serial backend"
            )
        if (1 << axis.pot.adc_bits) - 1 > POT_LIMIT:
            raise InvalidDriverSpec(
                f"rig {rig.name}: {name} has a {axis.pot.adc_bits}-bit ADC, beyond the CAN "
                "protocol's 16-bit potentiometer fields"
            )


class CanLink(WallClock):
    """Sequence numbers, CRC-8 and bounded retries on a python-can bus.

    `can.Bus(interface=..., channel=...)` reads python-can's own configuration
    (config file, CAN_* environment variables) for everything not given here.
    """

    def __init__(
        self,
        interface: str,
        channel: str | None,
        rig: Rig,
        reply_timeout_s: float = 0.25,
        retries: int = 3,
        heartbeat_period_s: float = 0.1,
        **bus_kwargs: object,
    ) -> None:
        if interface not in can.VALID_INTERFACES:
            known = ", ".join(sorted(can.VALID_INTERFACES))
            raise InvalidDriverSpec(f"unknown python-can interface {interface!r} (known: {known})")
        check_rig_fits(rig)
        self.name = f"can:{interface}:{channel or ''}"
        self.interface = interface
        self.channel = channel
        self.reply_timeout_s = reply_timeout_s
        self.retries = retries
        self.heartbeat_period_s = heartbeat_period_s
        self._bus_kwargs = bus_kwargs
        self._bus: can.BusABC | None = None
        self._tx_lock = threading.Lock()
        self._seq = 0
        WallClock.__init__(self)

    def open(self) -> None:
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in REPLY_IDS]
        try:
            self._bus = can.Bus(
                interface=self.interface,
                channel=self.channel,
                can_filters=filters,
                **self._bus_kwargs,
            )
        except (can.CanError, OSError, ValueError, ImportError, TypeError) as exc:
            raise TransportClosed(str(exc)) from None

    def transact(self, command: Command) -> Reply:
        self._seq = (self._seq + 1) % 256
        seq = self._seq
        frames = encode_command(seq, command)
        corrupt = 0
        for _ in range(1 + self.retries):
            for frame in frames:
                self._send(frame)
            assembler = ReplyAssembler(seq, command.op, self.now_s())
            deadline = time.monotonic() + self.reply_timeout_s
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                msg = self._recv(remaining)
                if msg is None:
                    break
                try:
                    reply = assembler.feed(msg)
                except FrameError as exc:
                    if exc.crc:
                        corrupt += 1
                        break  # resend at once: the device answers again
                    continue
                if reply is None:
                    continue
                if reply.nak in (Nak.CRC, Nak.SEQUENCE):
                    break
                return reply
        raise ReplyTimeout(
            f"no valid reply to {command.op.name} from {self.name} "
            f"after {1 + self.retries} attempts",
            corrupt,
        )

    def send_estop(self) -> None:
        bus = self._bus
        if bus is None:
            return
        try:
            with self._tx_lock:
                bus.send(estop_frame(), timeout=0.1)
        except Exception:  # best effort on a failing bus; never raise
            pass

    def _send(self, frame: can.Message) -> None:
        bus = self._require()
        try:
            with self._tx_lock:
                bus.send(frame, timeout=1.0)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportClosed(str(exc)) from None

    def _recv(self, timeout_s: float) -> can.Message | None:
        bus = self._require()
        try:
            return bus.recv(timeout=timeout_s)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportClosed(str(exc)) from None

    def _require(self) -> can.BusABC:
        if self._bus is None:
            raise TransportClosed("bus not open")
        return self._bus

    def close(self) -> None:
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:
                pass

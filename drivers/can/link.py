"""The host side of the CAN protocol over python-can (`--driver can:INTERFACE:CHANNEL`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import can

from cts_core.rig import AXIS_NAMES, Rig

from ..errors import InvalidDriverSpec
from ..link import RESEND, Resend, RetryingLink, TransportClosed, WallClock
from ..messages import Command, Nak, Reply
from ..timeouts import (
    ESTOP_SEND_TIMEOUT_S,
    HEARTBEAT_PERIOD_S,
    REPLY_TIMEOUT_S,
    RETRIES,
    WRITE_TIMEOUT_S,
)
from .bus import BusReader
from .codec import ReplyAssembler, encode_command, estop_frame, frame_limits, reply_ids


def check_rig_fits(rig: Rig) -> None:
    """The CAN frames carry 24-bit step counts and 16-bit potentiometers (the DBC's ranges):
    refuse rigs beyond."""
    limits = frame_limits()
    for name, axis in zip(AXIS_NAMES, rig.axes, strict=True):
        for end_mm in (axis.stroke_mm.min, axis.stroke_mm.max):
            steps = end_mm * axis.steps_per_mm
            if not limits.steps_min <= steps <= limits.steps_max:
                raise InvalidDriverSpec(
                    f"rig {rig.name}: {name} reaches {steps:.0f} steps, beyond the CAN "
                    f"protocol's 24-bit step fields ({limits.steps_min}..{limits.steps_max}); "
                    "use the serial backend"
                )
        if (1 << axis.pot.adc_bits) - 1 > limits.pot_max:
            raise InvalidDriverSpec(
                f"rig {rig.name}: {name} has a {axis.pot.adc_bits}-bit ADC, beyond the CAN "
                "protocol's 16-bit potentiometer fields"
            )


class CanLink(RetryingLink[can.Message, can.Message], WallClock):
    """Protocol 2 on a python-can bus: the frames of docs/can-protocol.md; the numbering
    (NEXT from `Id_Next`), the LAST check before a resend and the bounded retries are
    `RetryingLink`'s, shared with the serial link.

    `can.Bus(interface=..., channel=...)` reads python-can's own configuration
    (config file, CAN_* environment variables) for everything not given here. The
    frames are read on a thread of their own (`BusReader`), so the reply timeout holds
    whatever the interface's own read timeout.
    """

    def __init__(
        self,
        interface: str,
        channel: str | None,
        rig: Rig,
        reply_timeout_s: float = REPLY_TIMEOUT_S,
        retries: int = RETRIES,
        heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
        **bus_kwargs: Any,  # python-can's own options for the interface (bitrate...)
    ) -> None:
        if interface not in can.VALID_INTERFACES:
            known = ", ".join(sorted(can.VALID_INTERFACES))
            raise InvalidDriverSpec(f"unknown python-can interface {interface!r} (known: {known})")
        check_rig_fits(rig)
        RetryingLink.__init__(
            self, f"can:{interface}:{channel or ''}", reply_timeout_s, retries, heartbeat_period_s
        )
        WallClock.__init__(self)
        self.interface = interface
        self.channel = channel
        self._bus_kwargs = bus_kwargs
        self._bus: can.BusABC | None = None
        self._reader: BusReader | None = None

    def open(self) -> None:
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in reply_ids()]
        try:
            self._bus = can.Bus(
                interface=self.interface,
                channel=self.channel,
                can_filters=filters,
                **self._bus_kwargs,
            )
        except (can.CanError, OSError, ValueError, ImportError, TypeError) as exc:
            raise TransportClosed(str(exc)) from None
        self._reader = BusReader(self._bus, f"cts-can-rx-{self.name}")

    # --- the wire, for RetryingLink -----------------------------------------------------

    def _encode(self, seq: int, command: Command) -> list[can.Message]:
        # A MOVE is MoveA then MoveB, always both: the device holds a MoveA 50 ms at
        # most, so a resend of only the second half could not complete a lost first.
        return encode_command(seq, command)

    def _send(self, frame: can.Message) -> None:
        bus = self._require()
        try:
            bus.send(frame, timeout=WRITE_TIMEOUT_S)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportClosed(str(exc)) from None

    def _receive(self, deadline: float) -> can.Message | None:
        reader = self._reader
        if reader is None:
            raise TransportClosed("bus not open")
        try:
            return reader.get(deadline)
        except Exception as exc:  # whatever the interface raised: the bus failed
            raise TransportClosed(str(exc) or type(exc).__name__) from None

    def _reply_reader(
        self, seq: int, command: Command
    ) -> Callable[[can.Message], Reply | Resend | None]:
        assembler = ReplyAssembler(seq, command.op, self.now_s())

        def read(msg: can.Message) -> Reply | Resend | None:
            # Only frames with this Seq and, for an Ack, this command's opcode: a late
            # Ack to another command with the same number is never taken for this one.
            reply = assembler.feed(msg)
            if reply is not None and reply.nak in (Nak.CRC, Nak.SEQUENCE):
                # SEQUENCE: the MoveB found no MoveA of its pair (lost, or later than
                # 50 ms): nothing was done, so both halves go again at once.
                return RESEND
            return reply

        return read

    def _send_estop_frame(self) -> None:
        bus = self._bus
        if bus is not None:
            bus.send(estop_frame(), timeout=ESTOP_SEND_TIMEOUT_S)

    def _require(self) -> can.BusABC:
        if self._bus is None:
            raise TransportClosed("bus not open")
        return self._bus

    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.stop()
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:
                pass

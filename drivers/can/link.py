"""The host side of the CAN protocol over python-can (`--driver can:INTERFACE:CHANNEL`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can

from cts_core.rig import AXIS_NAMES, Rig

from ..errors import InvalidDriverSpec
from ..link import RESEND, Resend, RetryingLink, TransportClosed
from ..messages import Command, Nak, Reply
from .codec import POT_LIMIT, REPLY_IDS, STEPS_LIMIT, ReplyAssembler, encode_command, estop_frame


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


class CanLink(RetryingLink[can.Message, can.Message]):
    """Protocol 2 on a python-can bus: the frames of docs/can-protocol.md; the numbering
    (NEXT from `Id_Next`), the LAST check before a resend and the bounded retries are
    `RetryingLink`'s, shared with the serial link.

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
        **bus_kwargs: Any,  # python-can's own options for the interface (bitrate...)
    ) -> None:
        if interface not in can.VALID_INTERFACES:
            known = ", ".join(sorted(can.VALID_INTERFACES))
            raise InvalidDriverSpec(f"unknown python-can interface {interface!r} (known: {known})")
        check_rig_fits(rig)
        super().__init__(
            f"can:{interface}:{channel or ''}", reply_timeout_s, retries, heartbeat_period_s
        )
        self.interface = interface
        self.channel = channel
        self._bus_kwargs = bus_kwargs
        self._bus: can.BusABC | None = None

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

    # --- the wire, for RetryingLink -----------------------------------------------------

    def _encode(self, seq: int, command: Command) -> list[can.Message]:
        # A MOVE is MoveA then MoveB, always both: the device holds a MoveA 50 ms at
        # most, so a resend of only the second half could not complete a lost first.
        return encode_command(seq, command)

    def _send(self, frame: can.Message) -> None:
        bus = self._require()
        try:
            with self._tx_lock:
                bus.send(frame, timeout=1.0)
        except (can.CanError, OSError, ValueError) as exc:
            raise TransportClosed(str(exc)) from None

    def _receive(self, deadline: float) -> can.Message | None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        return self._recv(remaining)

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
            bus.send(estop_frame(), timeout=0.1)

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

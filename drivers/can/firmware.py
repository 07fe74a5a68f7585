"""The device side of the CAN protocol around a `DeviceCore`, on any python-can bus."""

from __future__ import annotations

import threading
import time
from typing import Any

import can

from ..messages import ACTING, Command, FrameError, Nak, Op, Reply
from ..sim.device import DeviceCore
from .bus import BusReader
from .codec import CommandAssembler, LoneMoveB, encode_reply, heartbeat_timeout_ms, is_estop

_TICK_S = 0.002
CONNECTION = 0
"""The CAN bus is one connection to the device core: it cannot tell hosts apart."""


class CanFirmware:
    """Frames in, frames out (pure, so it can be fuzzed). Invalid frames are ignored.

    `feed` takes each frame's arrival time (`now_s`, seconds on any monotonic clock;
    `time.monotonic()` when not given) for the MoveA/MoveB pair timeout.
    """

    def __init__(self, device: DeviceCore) -> None:
        heartbeat_timeout_ms(device.heartbeat_timeout_s)  # refuse one Ident cannot announce
        self.device = device
        self._assembler = CommandAssembler()
        # The last acting command the device accepted from the bus (fresh or duplicate):
        # what a lone MoveB may be the resend of.
        self._last_acting: tuple[int, Command] | None = None

    def feed(self, msg: can.Message, now_s: float | None = None) -> list[can.Message]:
        """The device's answer to one received frame (often none)."""
        faults = self.device.link_faults
        if faults.link_dead:
            return []
        if is_estop(msg):
            self._assembler.drop_pending()  # no half of a move survives an e-stop
            self.device.estop()  # whatever the frame holds, from whoever sent it
            return []
        try:
            result = self._assembler.feed(msg, time.monotonic() if now_s is None else now_s)
        except FrameError:
            return []  # not for us, or damaged: never acted on, does not feed the watchdog
        if result is not None and faults.take_lost_command():
            return []  # the command's frames were lost on the way in: never seen
        # A frame on 0x101-0x103 of the right length with a good CRC feeds the watchdog,
        # whatever its answer (a held MoveA included).
        self.device.heard(CONNECTION)
        if result is None:
            return []
        seq, opcode, what = result
        faults.count_command()
        if faults.link_dead:
            return []
        reply = self._answer(seq, what)
        if faults.take_drop():
            return []
        frames = encode_reply(seq, opcode, reply)
        if faults.take_corrupt():
            damaged = bytearray(frames[0].data)
            damaged[0] ^= 0x01
            frames[0] = can.Message(
                arbitration_id=frames[0].arbitration_id, data=bytes(damaged), is_extended_id=False
            )
        return frames

    def _answer(self, seq: int, what: Command | Nak | LoneMoveB) -> Reply:
        if isinstance(what, Nak):
            return Reply(nak=what)
        if isinstance(what, LoneMoveB):
            last = self._last_acting
            if last is None or last[0] != seq or last[1].op is not Op.MOVE:
                return Reply(nak=Nak.SEQUENCE)
            target = last[1].target
            if target is None or target[2] != what.dym:
                return Reply(nak=Nak.SEQUENCE)
            what = last[1]  # the resent second half of the last move: the device's duplicate
        reply = self.device.handle(seq, what, CONNECTION)
        if what.op in ACTING and reply.nak not in (Nak.STALE, Nak.CONTROLLER):
            self._last_acting = (seq, what)
        return reply


class CanFirmwareServer:
    """The CAN firmware simulator on a thread, on `can.Bus(interface, channel)`."""

    def __init__(
        self,
        device: DeviceCore,
        interface: str,
        channel: str | None,
        **bus_kwargs: Any,  # python-can's own options for its interface (bitrate...)
    ) -> None:
        self.device = device
        self.firmware = CanFirmware(device)
        self.bus = can.Bus(interface=interface, channel=channel, **bus_kwargs)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cts-can-firmware", daemon=True)

    def start(self) -> CanFirmwareServer:
        self._thread.start()
        return self

    def _run(self) -> None:
        # The frames on a thread of their own: the watchdog ticks on time whatever the
        # interface's own read timeout (python-can's serial interface: 0.1 s a read).
        reader = BusReader(self.bus, "cts-can-firmware-rx")
        try:
            self._serve(reader)
        finally:
            reader.stop()

    def _serve(self, reader: BusReader) -> None:
        while not self._stop.is_set():
            self.device.tick()
            try:
                msg = reader.get(time.monotonic() + _TICK_S)
            except Exception:  # the bus failed, whatever the interface raised
                return
            if msg is None:
                continue
            for out in self.firmware.feed(msg, time.monotonic()):
                try:
                    self.bus.send(out)
                except (can.CanError, OSError):
                    return

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.bus.shutdown()

    def wait(self) -> None:
        while self._thread.is_alive():
            self._thread.join(timeout=0.2)

    def __enter__(self) -> CanFirmwareServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

"""The device side of the CAN protocol around a `DeviceCore`, on any python-can bus."""

from __future__ import annotations

import threading
from typing import Any

import can

from ..messages import FrameError, Nak, Reply
from ..sim.device import DeviceCore
from .codec import ESTOP_ID, CommandAssembler, encode_reply

_TICK_S = 0.002


class CanFirmware:
    """Frames in, frames out (pure, so it can be fuzzed). Bad-CRC frames are ignored."""

    def __init__(self, device: DeviceCore) -> None:
        self.device = device
        self._assembler = CommandAssembler()

    def feed(self, msg: can.Message) -> list[can.Message]:
        faults = self.device.link_faults
        if faults.link_dead:
            return []
        if msg.arbitration_id == ESTOP_ID and not msg.is_extended_id:
            self.device.estop()  # any frame on this identifier, whatever it holds
            return []
        try:
            result = self._assembler.feed(msg)
        except FrameError:
            return []  # not for us, or damaged: never acted on
        if result is None:
            return []
        seq, opcode, what = result
        faults.count_command()
        if faults.link_dead:
            return []
        reply = Reply(nak=what) if isinstance(what, Nak) else self.device.handle(seq, what)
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
        while not self._stop.is_set():
            self.device.tick()
            try:
                msg = self.bus.recv(timeout=_TICK_S)
            except (can.CanError, OSError, ValueError):
                return
            if msg is None:
                continue
            for out in self.firmware.feed(msg):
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

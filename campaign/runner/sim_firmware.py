"""`--sim-firmware`: the CAN firmware simulator in this process, on a virtual bus."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from campaign.errors import InvalidInput
from cts_core.rig import Rig
from drivers.errors import InvalidDriverSpec
from drivers.uri import parse_driver_spec


@contextmanager
def in_process_can_firmware(spec: str, rig: Rig) -> Iterator[None]:
    """The CAN firmware simulator on `can:virtual:CHANNEL` while the block runs."""
    from drivers.can.firmware import CanFirmwareServer
    from drivers.sim.clock import ScaledClock
    from drivers.sim.local import sim_device
    from drivers.sim.model import SimParams

    try:
        parsed = parse_driver_spec(spec)
    except InvalidDriverSpec as exc:
        raise InvalidInput(str(exc)) from None
    if parsed.kind != "can" or parsed.interface != "virtual" or not parsed.channel:
        raise InvalidInput("--sim-firmware needs --driver can:virtual:CHANNEL")
    device = sim_device(
        rig, ScaledClock(1.0), SimParams(initial_mm=rig.park_mm), heartbeat_timeout_s=0.5
    )
    with CanFirmwareServer(device, "virtual", parsed.channel):
        yield

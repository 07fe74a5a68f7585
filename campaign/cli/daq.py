"""`cts daq-sim`: a simulated tunnel DAQ over TCP, for testing a matrix's `tcp:` steps."""

from __future__ import annotations

import time
from enum import StrEnum
from typing import Annotated

import typer

from campaign import output


class PoseChoice(StrEnum):
    measured = "measured"
    commanded = "commanded"


def daq_sim(
    port: Annotated[
        int, typer.Option("--port", min=0, max=65535, help="TCP port; 0 picks a free one.")
    ] = 7600,
    host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
    delay_s: Annotated[
        float, typer.Option("--delay-s", min=0.0, help="Wait this long before each answer.")
    ] = 0.0,
    mach_offset: Annotated[
        float,
        typer.Option(
            "--mach-offset", help="The 'actual' Mach number's offset from the requested one."
        ),
    ] = 0.0012,
    pose: Annotated[
        PoseChoice,
        typer.Option("--pose", help="The pose whose loads it answers: measured or commanded."),
    ] = PoseChoice.measured,
) -> None:
    """Serve the simulated DAQ (the store's balance loads in the parent's flow field, the
    tunnel's conditions) on HOST:PORT until Ctrl-C: one JSON line in, one JSON line out."""
    from functools import partial

    from campaign.daq import serve_tcp, simulated_reply

    try:
        server, where = serve_tcp(
            host, port, partial(simulated_reply, mach_offset=mach_offset, pose=pose.value), delay_s
        )
    except OSError as exc:
        from campaign.errors import InvalidInput

        raise InvalidInput(f"cannot listen on {host}:{port}: {exc}") from None
    output.plain(
        f'simulated DAQ listening on {where} (in the matrix: tcp: "{where}"); Ctrl-C stops it'
    )
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
        server.server_close()
        output.message(f"simulated DAQ: {getattr(server, 'served', 0)} requests served")

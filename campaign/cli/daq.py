"""`cts daq-sim`: a simulated tunnel DAQ over TCP, for testing a matrix's `tcp:` steps."""

from __future__ import annotations

import time
from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any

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

    from campaign.daq import simulated_reply

    served = _serve(
        host,
        port,
        partial(simulated_reply, mach_offset=mach_offset, pose=pose.value),
        delay_s,
        'simulated DAQ listening on {where} (in the matrix: tcp: "{where}"); Ctrl-C stops it',
    )
    output.message(f"simulated DAQ: {served} requests served")


def _serve(
    host: str,
    port: int,
    responder: Callable[[dict[str, Any]], dict[str, Any]],
    delay_s: float,
    banner: str,
) -> int:
    """Serve one JSON line in, one out, on HOST:PORT until Ctrl-C; how many were served."""
    from campaign.daq import serve_tcp
    from campaign.errors import InvalidInput

    try:
        server, where = serve_tcp(host, port, responder, delay_s)
    except OSError as exc:
        raise InvalidInput(f"cannot listen on {host}:{port}: {exc}") from None
    output.plain(banner.format(where=where))
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
        server.server_close()
    return int(getattr(server, "served", 0))


def instrument_sim(
    x_mm: Annotated[
        float, typer.Option("--x-mm", help="The model frame's origin in its frame: x, mm.")
    ] = 0.0,
    y_mm: Annotated[float, typer.Option("--y-mm", help="... and y, mm.")] = 0.0,
    rotation_deg: Annotated[
        float, typer.Option("--rotation-deg", help="Its axes turned from the model's, deg.")
    ] = 0.0,
    noise_mm: Annotated[
        float, typer.Option("--noise-mm", min=0.0, help="One reading's sigma in x and y, mm.")
    ] = 0.02,
    noise_deg: Annotated[
        float, typer.Option("--noise-deg", min=0.0, help="One reading's sigma in alpha, deg.")
    ] = 0.005,
    seed: Annotated[int, typer.Option("--seed", help="Of the readings' noise.")] = 0,
    port: Annotated[
        int | None,
        typer.Option("--port", min=0, max=65535, help="Serve over TCP instead (0: a free port)."),
    ] = None,
    host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
    read_reference: Annotated[
        str | None,
        typer.Option(
            "--read-reference",
            help="Print its reading of the model-frame mark X,Y (mm) as one line, and exit.",
        ),
    ] = None,
    samples: Annotated[
        int, typer.Option("--samples", min=1, help="Readings of the mark, averaged.")
    ] = 1,
) -> None:
    """A simulated external instrument for a matrix's `instrument` step: the simulator's truth
    (cts run --sim-truth), with noise, in a frame of its own. As a program: one request on
    stdin, one reply on stdout; with --port, a TCP service; with --read-reference, its
    reading of a reference mark."""
    import json
    import sys

    from campaign.daq import InstrumentFrame, NoTruth, instrument_reply
    from campaign.errors import InvalidInput

    frame = InstrumentFrame(x_mm, y_mm, rotation_deg, noise_mm, noise_deg, seed)
    if read_reference is not None:
        from campaign.cli.options import parse_point_mm
        from campaign.daq import read_mark

        mark = parse_point_mm(read_reference, "--read-reference")
        x, y = read_mark(frame, mark, samples)
        print(f"{x:.4f},{y:.4f}")
        sigma = noise_mm / samples**0.5
        output.message(
            f"cts: the model frame's mark ({mark[0]:g}, {mark[1]:g}) in the instrument's "
            f"frame, the mean of {samples} reading(s), sigma {sigma:.4g} mm: cts calibrate "
            f"geometry --reference {x:.4f},{y:.4f}={mark[0]:g},{mark[1]:g} "
            f"--reference-sigma-mm {sigma:.4g}"
        )
        return
    if port is None:
        try:
            request = json.loads(sys.stdin.read(1 << 20))
            reply = instrument_reply(request, frame)
        except (ValueError, TypeError, KeyError) as exc:  # NoTruth is a ValueError
            raise InvalidInput(f"instrument-sim: {exc}") from None
        print(json.dumps(reply))
        return

    def respond(request: dict[str, object]) -> dict[str, object]:
        try:
            return instrument_reply(request, frame)
        except NoTruth as exc:
            return {"status": "error", "message": str(exc)}

    _serve(
        host,
        port,
        respond,
        0.0,
        'simulated instrument on {where} (in the matrix: instrument: {{tcp: "{where}"}}); '
        "Ctrl-C stops it",
    )

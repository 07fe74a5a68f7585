"""A simulated tunnel DAQ served over TCP by cts itself (`cts daq-sim`), for testing a
matrix's `tcp:` steps without the tunnel. The same loads as examples/sim_daq.py (a test
checks they agree): one JSON line in, one JSON line out, per connection."""

from __future__ import annotations

import json
import math
import socketserver
import threading
import time
from collections.abc import Callable
from typing import Any

STORE_AREA_M2 = 0.0020
STORE_LENGTH_M = 0.20
MAX_REQUEST_BYTES = 1 << 20


def _loads(
    mach: float, pressure_bar: float, x_mm: float, y_mm: float, alpha_deg: float
) -> dict[str, float]:
    q = 0.7 * pressure_bar * 1e5 * mach * mach
    qs = q * STORE_AREA_M2
    interference = math.exp(y_mm / 40.0) * (1.0 - 0.5 * math.tanh(x_mm / 150.0))
    cn = 0.075 * alpha_deg - 0.25 * interference
    ca = 0.30 + 0.0015 * alpha_deg * alpha_deg + 0.05 * interference
    cm = -0.012 * alpha_deg + 0.06 * interference
    cy = 0.02 * interference * math.sin(x_mm / 40.0)
    return {
        "normal_force_N": round(qs * cn, 4),
        "axial_force_N": round(qs * ca, 4),
        "side_force_N": round(qs * cy, 4),
        "pitching_moment_Nm": round(qs * STORE_LENGTH_M * cm, 5),
        "dynamic_pressure_Pa": round(q, 1),
    }


def simulated_reply(
    request: dict[str, Any], mach_offset: float = 0.0012, pressure_offset_bar: float = -0.0031
) -> dict[str, Any]:
    """The reply of the simulated DAQ to one request (acquire: loads; conditions: the
    tunnel's conditions, off the requested ones by the offsets)."""
    mach, pressure = float(request["mach"]), float(request["pressure_bar"])
    if request.get("step") == "conditions":
        values = {
            "mach": round(mach + mach_offset, 4),
            "pressure_bar": round(pressure + pressure_offset_bar, 4),
            "total_temperature_K": 291.4,
        }
        return {"status": "ok", "values": values, "message": f"tunnel at Mach {values['mach']}"}
    pose = request.get("measured") or request["commanded"]
    values = _loads(mach, pressure, pose["x_mm"], pose["y_mm"], pose["alpha_deg"])
    return {
        "status": "ok",
        "values": values,
        "message": f"balance: N = {values['normal_force_N']:+.2f} N",
    }


Responder = Callable[[dict[str, Any]], dict[str, Any]]


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True
    responder: Responder
    delay_s: float
    served: int


class _Handler(socketserver.StreamRequestHandler):
    server: _Server

    def handle(self) -> None:
        line = self.rfile.readline(MAX_REQUEST_BYTES)
        try:
            reply = self.server.responder(json.loads(line))
        except (ValueError, KeyError, TypeError) as exc:
            reply = {"status": "error", "message": f"bad request: {exc}"}
        if self.server.delay_s:
            time.sleep(self.server.delay_s)
        self.wfile.write((json.dumps(reply) + "\n").encode())
        self.server.served += 1


def serve_tcp(
    host: str = "127.0.0.1",
    port: int = 0,
    responder: Responder = simulated_reply,
    delay_s: float = 0.0,
) -> tuple[socketserver.ThreadingTCPServer, str]:
    """Start the server in a thread; returns it (call .shutdown()) and its HOST:PORT."""
    server = _Server((host, port), _Handler)
    server.responder, server.delay_s, server.served = responder, delay_s, 0
    threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True, name="daq-sim").start()
    bound_host, bound_port = server.server_address[:2]
    text = bound_host.decode() if isinstance(bound_host, bytes) else str(bound_host)
    return server, f"{text}:{bound_port}"

"""A simulated tunnel DAQ served over TCP by cts itself (`cts daq-sim`), for testing a
matrix's `tcp:` steps and flying captive trajectories without the tunnel: an aerodynamic
model of the store in the parent's flow field. The same loads as examples/sim_daq.py (a
test checks they agree): one JSON line in, one JSON line out, per connection."""

from __future__ import annotations

import json
import math
import socketserver
import threading
import time
from collections.abc import Callable
from typing import Any

from cts_core.trajectory import Coefficients, ModelPose, Stepper, fly
from schemas.trajectory_setup import Trajectory

# The store model of the ttp rig (docs/collision.md): 20 mm in diameter, its reference
# area the cross-section and its reference length the diameter.
STORE_AREA_M2 = math.pi * 0.010**2
STORE_LENGTH_M = 0.020
MAX_REQUEST_BYTES = 1 << 20
# How far the simulated tunnel's "actual" conditions are from those requested.
MACH_OFFSET = 0.0012
PRESSURE_OFFSET_BAR = -0.0031
# The parent's interference fades with the store's depth below its carriage height (the
# pylon's) over this many millimetres of the model frame.
INTERFERENCE_DEPTH_MM = 25.0


def coefficients(x_mm: float, y_mm: float, alpha_deg: float) -> tuple[float, float, float, float]:
    """The store's (C_N, C_A, C_m, C_Y) at a pose of the model frame, in its body axes at
    the balance centre: normal force up, axial force aft, pitching moment nose-up.

    Normal-force and moment slopes that grow with incidence (a linear term and a
    cross-flow term in sin(alpha) |sin(alpha)|), a statically stable store, and
    the parent's interference (a push away from it and a nose-down moment) fading
    with the depth below the pylon and downstream of it.
    """
    s = math.sin(math.radians(alpha_deg))
    c = math.cos(math.radians(alpha_deg))
    depth = max(0.0, -y_mm)
    interference = math.exp(-depth / INTERFERENCE_DEPTH_MM) * (1.0 - 0.4 * math.tanh(x_mm / 150.0))
    cn = 8.0 * s * c + 12.0 * s * abs(s) - 0.6 * interference
    ca = 0.30 + 0.8 * s * s + 0.08 * interference
    cm = -10.0 * s * c - 15.0 * s * abs(s) - 0.5 * interference
    cy = 0.02 * interference * math.sin(x_mm / 40.0)
    return cn, ca, cm, cy


def _loads(
    mach: float, pressure_bar: float, x_mm: float, y_mm: float, alpha_deg: float
) -> dict[str, float]:
    """The balance's loads (N, N m) in the tunnel's actual conditions (the pressure static)."""
    q = 0.7 * pressure_bar * 1e5 * mach * mach
    qs = q * STORE_AREA_M2
    cn, ca, cm, cy = coefficients(x_mm, y_mm, alpha_deg)
    return {
        "normal_force_N": round(qs * cn, 4),
        "axial_force_N": round(qs * ca, 4),
        "side_force_N": round(qs * cy, 4),
        "pitching_moment_Nm": round(qs * STORE_LENGTH_M * cm, 6),
        "dynamic_pressure_Pa": round(q, 1),
    }


def simulated_reply(
    request: dict[str, Any],
    mach_offset: float = MACH_OFFSET,
    pressure_offset_bar: float = PRESSURE_OFFSET_BAR,
    pose: str = "measured",
) -> dict[str, Any]:
    """The reply of the simulated DAQ to one request (acquire: the loads at the `measured`
    pose, or at the `commanded` one; conditions: the tunnel's conditions, off the
    requested ones by the offsets). The loads are those of the actual conditions."""
    mach = float(request["mach"]) + mach_offset
    pressure = float(request["pressure_bar"]) + pressure_offset_bar
    if request.get("step") == "conditions":
        values = {
            "mach": round(mach, 4),
            "pressure_bar": round(pressure, 4),
            "total_temperature_K": 291.4,
        }
        return {"status": "ok", "values": values, "message": f"tunnel at Mach {values['mach']}"}
    at = (request.get("measured") if pose == "measured" else None) or request["commanded"]
    values = _loads(round(mach, 4), round(pressure, 4), at["x_mm"], at["y_mm"], at["alpha_deg"])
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


def aerodynamics(pose: ModelPose) -> Coefficients:
    """The simulated store's coefficients at a model pose, as cts reduces them from the
    loads above (without their rounding): what an offline integration flies."""
    cn, ca, cm, _ = coefficients(pose.x_mm, pose.y_mm, pose.alpha_deg)
    return Coefficients(cn, ca, cm)


def fly_offline(
    trajectory: Trajectory, accept: Callable[[ModelPose], str] | None = None
) -> Stepper:
    """A matrix's trajectory flown offline, no rig, through the simulated store's model."""
    return fly(
        trajectory.model,
        trajectory.carriage,
        trajectory.method,
        trajectory.dt_s,
        trajectory.ends,
        aerodynamics,
        accept,
    )

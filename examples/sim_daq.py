#!/usr/bin/env python3
"""A simulated tunnel DAQ for cts: the template of the DAQ side (docs/acquisition.md).

cts runs it at every point once the model is settled and measured:

    python3 sim_daq.py [--files DIR] [--pose measured|commanded]

It reads the point as one JSON object on stdin (the same values are in the
CTS_* environment variables) and prints one JSON object on stdout:

    {"status": "ok", "values": {"normal_force_N": ...}, "files": [...], "message": "..."}

For an `acquire` step it returns the balance loads of the store in the parent's
flow field at the measured pose (`--pose commanded`: at the commanded one):
normal-force and moment slopes that grow with incidence, a stable store, and
the parent's interference fading as it drops away below the pylon; enough to
fly a captive trajectory (docs/trajectory.md). For a `conditions` step, the
tunnel's "actual" Mach number and pressure, a little off the requested ones;
the loads are those of these actual conditions. With --files DIR it also
writes a small CSV of pressure-scanner readings per acquisition and names it.

Standard library only: copy it and replace `acquire` with the call to your DAQ.
"""

from __future__ import annotations

import json
import math
import os
import sys

STORE_AREA_M2 = math.pi * 0.010**2  # reference area of the store model (20 mm across)
STORE_LENGTH_M = 0.020  # reference length, for the pitching moment: the diameter
MACH_OFFSET = 0.0012  # the tunnel's "actual" conditions, a little off those requested
PRESSURE_OFFSET_BAR = -0.0031
INTERFERENCE_DEPTH_MM = 25.0  # the parent's interference fades over this depth


def coefficients(x_mm: float, y_mm: float, alpha_deg: float) -> tuple:
    """(C_N, C_A, C_m, C_Y) in body axes at the balance centre (normal up, axial aft,
    moment nose-up): slopes that grow with incidence, a stable store, and the parent's
    interference fading with the depth below the pylon."""
    s = math.sin(math.radians(alpha_deg))
    c = math.cos(math.radians(alpha_deg))
    depth = max(0.0, -y_mm)
    interference = math.exp(-depth / INTERFERENCE_DEPTH_MM) * (1.0 - 0.4 * math.tanh(x_mm / 150.0))
    cn = 8.0 * s * c + 12.0 * s * abs(s) - 0.6 * interference
    ca = 0.30 + 0.8 * s * s + 0.08 * interference
    cm = -10.0 * s * c - 15.0 * s * abs(s) - 0.5 * interference
    cy = 0.02 * interference * math.sin(x_mm / 40.0)
    return cn, ca, cm, cy


def loads(mach: float, pressure_bar: float, x_mm: float, y_mm: float, alpha_deg: float) -> dict:
    """Balance loads of the store (N, N m) in the tunnel's actual conditions."""
    q = 0.7 * pressure_bar * 1e5 * mach * mach  # dynamic pressure, Pa (static pressure)
    qs = q * STORE_AREA_M2
    cn, ca, cm, cy = coefficients(x_mm, y_mm, alpha_deg)
    return {
        "normal_force_N": round(qs * cn, 4),
        "axial_force_N": round(qs * ca, 4),
        "side_force_N": round(qs * cy, 4),
        "pitching_moment_Nm": round(qs * STORE_LENGTH_M * cm, 6),
        "dynamic_pressure_Pa": round(q, 1),
    }


def conditions(mach: float, pressure_bar: float) -> dict:
    """The tunnel's "actual" conditions: a little off what was requested."""
    return {
        "mach": round(mach + MACH_OFFSET, 4),
        "pressure_bar": round(pressure_bar + PRESSURE_OFFSET_BAR, 4),
        "total_temperature_K": 291.4,
    }


def reply_for(request: dict, files_dir: str | None = None, at: str = "measured") -> dict:
    actual = conditions(float(request["mach"]), float(request["pressure_bar"]))
    if request.get("step") == "conditions":
        return {"status": "ok", "values": actual, "message": f"tunnel at Mach {actual['mach']}"}
    pose = (request.get("measured") if at == "measured" else None) or request["commanded"]
    mach, pressure = actual["mach"], actual["pressure_bar"]
    values = loads(mach, pressure, pose["x_mm"], pose["y_mm"], pose["alpha_deg"])
    reply = {
        "status": "ok",
        "values": values,
        "message": f"balance: N = {values['normal_force_N']:+.2f} N",
    }
    if files_dir:
        os.makedirs(files_dir, exist_ok=True)
        name = os.path.join(
            files_dir,
            f"{request['run']}-{request['index']}-"
            f"a{request['attempt']}-n{request.get('acquisition', 1)}.csv",
        )
        with open(name, "w") as f:
            f.write("tap,cp\n")
            for tap in range(8):
                f.write(f"{tap},{-0.4 + 0.1 * tap + 0.01 * pose['alpha_deg']:.4f}\n")
        reply["files"] = [name]
    return reply


def main(argv: list[str]) -> int:
    files_dir = argv[argv.index("--files") + 1] if "--files" in argv else None
    at = argv[argv.index("--pose") + 1] if "--pose" in argv else "measured"
    try:
        request = json.loads(sys.stdin.read())
        print(json.dumps(reply_for(request, files_dir, at)))
    except (ValueError, KeyError, TypeError) as exc:
        print(json.dumps({"status": "error", "message": f"bad request: {exc}"}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

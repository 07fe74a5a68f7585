#!/usr/bin/env python3
"""A simulated tunnel DAQ for cts: the template of the DAQ side (docs/acquisition.md).

cts runs it at every point once the model is settled and measured:

    python3 sim_daq.py [--files DIR]

It reads the point as one JSON object on stdin (the same values are in the
CTS_* environment variables) and prints one JSON object on stdout:

    {"status": "ok", "values": {"normal_force_N": ...}, "files": [...], "message": "..."}

For an `acquire` step it returns balance loads of the store that vary with the
measured pose (a store under a parent's pylon: the interference fades as it
drops away); for a `conditions` step, the tunnel's "actual" Mach number and
pressure, a little off the requested ones. With --files DIR it also writes a
small CSV of pressure-scanner readings per acquisition and names it.

Standard library only: copy it and replace `acquire` with the call to your DAQ.
"""

from __future__ import annotations

import json
import math
import os
import sys

STORE_AREA_M2 = 0.0020  # reference area of the store model
STORE_LENGTH_M = 0.20  # reference length, for the pitching moment


def loads(mach: float, pressure_bar: float, x_mm: float, y_mm: float, alpha_deg: float) -> dict:
    """Balance loads of the store (N, N m): lift slope plus the parent's interference."""
    q = 0.7 * pressure_bar * 1e5 * mach * mach  # dynamic pressure, Pa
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


def conditions(mach: float, pressure_bar: float) -> dict:
    """The tunnel's "actual" conditions: a little off what was requested."""
    return {
        "mach": round(mach + 0.0012, 4),
        "pressure_bar": round(pressure_bar - 0.0031, 4),
        "total_temperature_K": 291.4,
    }


def reply_for(request: dict, files_dir: str | None = None) -> dict:
    mach, pressure = float(request["mach"]), float(request["pressure_bar"])
    if request.get("step") == "conditions":
        return {
            "status": "ok",
            "values": conditions(mach, pressure),
            "message": f"tunnel at Mach {mach + 0.0012:.4f}",
        }
    pose = request.get("measured") or request["commanded"]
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
    try:
        request = json.loads(sys.stdin.read())
        print(json.dumps(reply_for(request, files_dir)))
    except (ValueError, KeyError, TypeError) as exc:
        print(json.dumps({"status": "error", "message": f"bad request: {exc}"}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

#!/usr/bin/env python3
"""Fly a matrix's captive trajectory offline, with no rig, through the simulated DAQ's
aerodynamic model, and print it as a prediction CSV (t_s, x_m, z_m, theta_deg):

    python examples/predict_trajectory.py examples/trajectory.yaml [RUN] > prediction.csv

(the matrix is read first: write to another file than the one it names in `prediction:`).

This is how examples/trajectory-prediction.csv was made. Replace `aerodynamics` by your
own model (a function of the model pose giving C_N, C_A, C_m) to predict with it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from campaign.daq.sim import fly_offline
from schemas.expand import load_matrix
from schemas.source import SourceError


def main(argv: list[str]) -> int:
    try:
        matrix = load_matrix(Path(argv[0]))
    except SourceError as exc:
        print(exc, file=sys.stderr)
        return 2
    runs = [r for r in matrix.runs if r.trajectory is not None and argv[1:] in ([], [r.id])]
    if not runs or runs[0].trajectory is None:
        print(f"no trajectory run {' '.join(argv[1:])} in {argv[0]}", file=sys.stderr)
        return 2
    flown = fly_offline(runs[0].trajectory)
    print("t_s,x_m,z_m,theta_deg")
    for s in flown.states:
        print(f"{s.t_s:.6g},{s.x_m:.9g},{s.z_m:.9g},{s.theta_deg:.9g}")
    print(f"# {flown.ended}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

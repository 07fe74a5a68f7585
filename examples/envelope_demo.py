"""Render the ttp collision envelope for a store-separation sweep (and a few bad points).

Run: python examples/envelope_demo.py [OUT_DIR]
Writes envelope_sweep.png (a typical sweep) and envelope_excursions.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from campaign.planning import Approach, PlannedPoints, Stops, park_steps, plan_route, plot_envelope
from cts_core import check_movers, inverse
from cts_core.gate import MoveGate
from cts_core.steps import step_rows_to_movers
from schemas.rig import load_rig


def planned(rig, poses: np.ndarray, theta_deg: float) -> PlannedPoints:
    """Route a list of (x, y, alpha) the way `cts plan` does: limits, then every leg."""
    m = inverse(poses[:, 0], poses[:, 1], poses[:, 2], theta_deg, rig.geometry)
    q = np.column_stack((m.dx_mm, m.dyf_mm, m.dym_mm))
    limits = check_movers(rig.workspace, q[:, 0], q[:, 1], q[:, 2], theta_deg)
    inside = np.array([r is None for r in limits])
    keys = [("demo", i) for i in range(len(q))]
    stops = Stops.build(keys, [theta_deg] * len(q), q, inside)
    route = plan_route(stops, rig, Approach(), park_steps(rig), None, MoveGate(rig))
    refused = ~inside | np.array([k in route.refused for k in keys])
    for i in np.flatnonzero(refused)[:8]:
        why = route.refused[keys[i]].reason if inside[i] else limits[i].reason
        print(f"point {i} {poses[i].round(1).tolist()}: refused: {why}")
    legs = route.legs
    clearance = np.array(
        [
            min((leg.min_clearance_mm for leg in route.by_point.get(k, ())), default=np.nan)
            for k in keys
        ]
    )
    return PlannedPoints(
        q,
        theta_deg,
        clearance,
        refused,
        np.array(rig.park_mm),
        [f"#{i}" for i in range(len(q))],
        legs_mm=step_rows_to_movers(
            np.array([[leg.start_steps, leg.end_steps] for leg in legs]), rig.steps_per_mm
        ),
        legs_clearance_mm=np.array([leg.min_clearance_mm for leg in legs]),
    )


def sweep() -> np.ndarray:
    xs, ys, alphas = np.linspace(40, 150, 5), np.linspace(-10, -50, 3), (-4.0, 0.0, 4.0)
    return np.array([(x, y, a) for x in xs for y in ys for a in alphas])


def main(out_dir: str = ".") -> None:
    rig = load_rig("ttp")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    print(plot_envelope(rig, planned(rig, sweep(), 0.0), out / "envelope_sweep.png"))
    bad = np.array(
        [
            (20.0, -20.0, 0.0),
            (60.0, 5.0, 4.0),
            (120.0, -110.0, -10.0),
            (200.0, -60.0, 0.0),
            (250.0, -100.0, 8.0),
            (80.0, -40.0, 0.0),
            (40.0, 18.0, 0.0),
            (10.0, -10.0, 0.0),
        ]
    )
    print(plot_envelope(rig, planned(rig, bad, 0.0), out / "envelope_excursions.png"))


if __name__ == "__main__":
    main(*sys.argv[1:2])

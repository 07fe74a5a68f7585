"""Collision-check throughput: a 10,000-point route, every pose and every leg between them.

Run: python bench/collision.py [N]
Target (issue 4): <= 2 s for 10,000 points including every leg of the route (park
-> p0 -> ... -> p[N-1] -> park) on the 2-core reference machine: straight moves
(no backlash compensation), and with the default approach legs.

The plan is a store-separation grid on the ttp rig at theta 0 (x 40..150 mm,
y -5..-60 mm, alpha -4..4 deg, alpha innermost, serpentine), so most moves are
small and near the parent pylon; the grid's wrap-around moves are large.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from campaign.planning import Approach, Stops, park_steps, plan_route
from cts_core import check_movers, inverse
from cts_core.clearance import pose_clearance
from cts_core.gate import MoveGate
from cts_core.scene import scene_for
from schemas.rig import load_rig


def grid_plan(n: int) -> np.ndarray:
    n_alpha = 20
    n_y = 20
    n_x = max(1, n // (n_alpha * n_y))
    rows = []
    for i, x in enumerate(np.linspace(40, 150, n_x)):
        for j, y in enumerate(np.linspace(-5, -60, n_y)):
            alphas = np.linspace(-4, 4, n_alpha)
            for a in alphas if (i * n_y + j) % 2 == 0 else alphas[::-1]:
                rows.append((x, y, a))
    return np.asarray(rows[:n])


def main(n: int = 10_000) -> None:
    rig = load_rig("ttp")
    scene = scene_for(rig)
    poses = grid_plan(n)
    m = inverse(poses[:, 0], poses[:, 1], poses[:, 2], 0.0)
    q = np.column_stack((m.dx_mm, m.dyf_mm, m.dym_mm))
    allowed = np.array(
        [r is None for r in check_movers(rig.workspace, q[:, 0], q[:, 1], q[:, 2], 0.0)]
    )
    keys = [("G", i) for i in range(len(q))]
    stops = Stops.build(keys, [0.0] * len(q), q, allowed)

    t0 = time.perf_counter()
    pose_clearance(scene, q[:, 0], q[:, 1], q[:, 2], 0.0)
    t_pose = time.perf_counter() - t0
    print(
        f"points                               {len(q)}  ({int((~allowed).sum())} outside limits)"
    )
    print(f"pose clearance of every point        {t_pose * 1e3:8.1f} ms")
    for label, approach in (("straight legs", Approach(0)), ("with approach legs", Approach())):
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            route = plan_route(stops, rig, approach, park_steps(rig), None, MoveGate(rig))
            best = min(best, time.perf_counter() - t0)
        ok = [leg.min_clearance_mm for leg in route.legs]
        print(
            f"whole route, {label:18s} {best * 1e3:8.1f} ms  (best of 3): {len(route.legs)} "
            f"legs, {len(route.refused)} refused, lowest clearance {min(ok):.2f} mm; "
            f"target (<= 2 s): {'met' if best <= 2.0 else 'NOT met'}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)

"""Planning speed: a 10,000-point matrix end to end, and --order shortest on 500 points.

Run: python bench/plan.py
Targets (issue 3): 10,000 points with every check in at most 2 s; shortest
order of a 500-point run within 5 s, with the move time it saves.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from campaign.output import duration
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix

GRID_MATRIX = """\
campaign: bench-10k
runs:
  - id: G
    mach: [0.6, 0.8, 0.95, 1.1]
    pressure_bar: [0.9, 1.1]
    theta_deg: 0
    points:
      - grid:
          x_mm: {start: 0, stop: 124, step: 4}
          y_mm: {start: 0, stop: -76, step: -4}
          alpha_deg: [-2, 0]
"""


def scattered_matrix(n: int, seed: int = 3) -> str:
    rng = np.random.default_rng(seed)
    lines = ["campaign: bench-500", "runs:", "  - id: S", "    mach: 0.8", "    pressure_bar: 1.0",
             "    theta_deg: 0", "    points:"]  # fmt: skip
    for x, y, a in zip(
        rng.uniform(0, 150, n), rng.uniform(-80, 0, n), rng.uniform(-3, 3, n), strict=True
    ):
        lines.append(f"      - {{x_mm: {x:.2f}, y_mm: {y:.2f}, alpha_deg: {a:.2f}}}")
    return "\n".join(lines) + "\n"


def timed(fn):
    t0 = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "big.yaml"
        big.write_text(GRID_MATRIX)
        inputs, t_load = timed(lambda: open_inputs(big, None))
        plan, t_plan = timed(lambda: plan_matrix(inputs.matrix, inputs.rig))
        total = t_load + t_plan
        print(f"10k matrix: {len(plan.points)} points, {plan.refused} refused")
        print(f"  read + validate + expand  {t_load * 1e3:8.1f} ms")
        print(f"  plan (IK, limits, collision paths, steps, times) {t_plan * 1e3:8.1f} ms")
        print(
            f"  total                     {total * 1e3:8.1f} ms  (target <= 2000 ms: "
            f"{'met' if total <= 2 else 'NOT met'})"
        )

        small = Path(tmp) / "scattered.yaml"
        small.write_text(scattered_matrix(500))
        inputs = open_inputs(small, None)
        written = plan_matrix(inputs.matrix, inputs.rig, "as-written")
        short, t_short = timed(lambda: plan_matrix(inputs.matrix, inputs.rig, "shortest"))
        saved = written.total_move_s - short.total_move_s
        print(
            f"500-point run, shortest order: {t_short:.2f} s (target <= 5 s: "
            f"{'met' if t_short <= 5 else 'NOT met'})"
        )
        print(
            f"  move time as written {duration(written.total_move_s)}, shortest "
            f"{duration(short.total_move_s)}: saves {duration(saved)} "
            f"({100 * saved / written.total_move_s:.0f} %)"
        )


if __name__ == "__main__":
    main()

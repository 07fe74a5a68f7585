"""Planning speed: 10,000-point matrices end to end, and --order shortest on 500 points.

Run: python bench/plan.py
Targets: 10,000 points with every leg of the route checked (approach and park
legs included) in at most 2 s, in process and through the installed `cts plan`;
shortest order of a 500-point run within 5 s, with the move time it saves.

Two 10k matrices: a grid flown at 8 tunnel conditions (the same legs again and
again: the gate checks each distinct leg once), and 10,000 scattered points in
10 runs at 5 sting tip angles, where every leg is new.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from campaign.output import duration
from campaign.planning import open_inputs, plan_matrix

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


def scattered_matrix(n: int, seed: int = 3, runs: int = 1) -> str:
    rng = np.random.default_rng(seed)
    lines = [f"campaign: bench-{n}", "runs:"]
    for r in range(runs):
        theta = [0, 2, 4, -2, 6][r % 5]
        lines += [
            f"  - id: S{r}",
            "    mach: 0.8",
            "    pressure_bar: 1.0",
            f"    theta_deg: {theta}",
            "    points:",
        ]
        k = n // runs
        for x, y, a in zip(
            rng.uniform(0, 150, k), rng.uniform(-80, 0, k), rng.uniform(-3, 3, k), strict=True
        ):
            lines.append(f"      - {{x_mm: {x:.2f}, y_mm: {y:.2f}, alpha_deg: {a + theta:.2f}}}")
    return "\n".join(lines) + "\n"


def plan_10k(path: Path, label: str) -> None:
    inputs, t_load = timed(lambda: open_inputs(path, None))
    plan, t_plan = timed(lambda: plan_matrix(inputs.matrix, inputs.rig))
    total = t_load + t_plan
    legs = len(plan.route.legs)
    distinct = len({leg.key for leg in plan.route.legs})
    print(
        f"{label}: {len(plan.points)} points, {plan.refused} refused, {legs} legs "
        f"({distinct} distinct) checked"
    )
    print(f"  read + validate + expand  {t_load * 1e3:8.1f} ms")
    print(f"  plan (IK, limits, every leg's path, steps, times) {t_plan * 1e3:8.1f} ms")
    print(
        f"  total in process          {total * 1e3:8.1f} ms  (target <= 2000 ms: "
        f"{'met' if total <= 2 else 'NOT met'})"
    )
    cts = Path(sys.executable).with_name("cts")
    if cts.exists():
        t0 = time.perf_counter()
        done = subprocess.run(
            [str(cts), "plan", str(path), "--format", "json"], capture_output=True, check=False
        )
        t_cli = time.perf_counter() - t0
        print(
            f"  `cts plan --format json`, whole process {t_cli * 1e3:8.1f} ms "
            f"(exit {done.returncode}; target <= 2000 ms: {'met' if t_cli <= 2 else 'NOT met'})"
        )


def timed(fn):
    t0 = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - t0


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "big.yaml"
        big.write_text(GRID_MATRIX)
        plan_10k(big, "10k grid at 8 conditions")
        scattered = Path(tmp) / "scattered-10k.yaml"
        scattered.write_text(scattered_matrix(10_000, runs=10))
        plan_10k(scattered, "10k scattered points, 10 runs, 5 thetas")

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

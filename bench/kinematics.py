"""Kinematics throughput: forward + inverse over 1e6 poses against a sin+cos floor.

Run: python bench/kinematics.py [N]
Target (issue 2): forward+inverse <= 5x the floor; one scalar call < 20 us.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np

from cts_core import forward, inverse


def best_of(fn: Callable[[], object], repeat: int = 7) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(n: int = 1_000_000) -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 250.0, n)
    y = rng.uniform(-60.0, 60.0, n)
    alpha = rng.uniform(-15.0, 15.0, n)
    theta_scalar = 4.0
    theta_array = rng.uniform(-15.0, 15.0, n)

    def round_trip(theta):
        m = inverse(x, y, alpha, theta)
        return forward(m.dx_mm, m.dyf_mm, m.dym_mm, theta)

    floor = best_of(lambda: (np.sin(alpha), np.cos(alpha)))
    fixed = best_of(lambda: round_trip(theta_scalar))
    varying = best_of(lambda: round_trip(theta_array))
    pose = round_trip(theta_array)
    err = max(np.max(np.abs(pose.x_mm - x)), np.max(np.abs(pose.y_mm - y)))

    calls = 20_000
    xs, ys, als = (v[:calls].tolist() for v in (x, y, alpha))

    def scalar_inverse():
        for i in range(calls):
            inverse(xs[i], ys[i], als[i], theta_scalar)

    def scalar_forward():
        for i in range(calls):
            forward(10.0 + i * 1e-3, -5.0, 5.0, theta_scalar)

    inv_us = best_of(scalar_inverse, 3) / calls * 1e6
    fwd_us = best_of(scalar_forward, 3) / calls * 1e6

    print(f"poses                                {n}")
    print(f"floor: np.sin + np.cos               {floor * 1e3:8.2f} ms")
    for label, t in (("theta fixed per run", fixed), ("theta per pose     ", varying)):
        print(f"forward+inverse, {label} {t * 1e3:8.2f} ms  ({t / floor:.2f}x floor)")
    print(f"round-trip max error                 {err:.2e} mm")
    print(f"scalar inverse, one call             {inv_us:8.2f} us")
    print(f"scalar forward, one call             {fwd_us:8.2f} us")
    ok = varying <= 5 * floor and max(inv_us, fwd_us) < 20
    print("target (<= 5x floor, scalar < 20 us): " + ("met" if ok else "NOT met"))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)

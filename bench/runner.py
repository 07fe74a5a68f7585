"""Runner overhead per point, in process and through the `cts` command, and logger throughput.

Run: python bench/runner.py [POINTS]
Targets (issue 6): with the simulator at zero motion time, --yes and logging
on, the runner's own overhead per point is at most 1 ms; the logger sustains
at least 100,000 sample messages per second. Issue 13: through the installed
`cts run --yes` command, whole process, at most 1.5 ms per point, measured as
the difference between a 1,000-point and a 10-point campaign (the best of five
of each, taken in turn); its CPU share is printed beside it, as the rest is the
disk's fsync of every decision.

Zero motion time: the ttp rig with movers a million times faster
(bench/fast_rig.py) and no settle time, on sim:inf, so what is timed is the
runner itself: the path check of every move, the commands, the potentiometer
samples, the measurement, the durable (fsynced) decision.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

from fast_rig import FAST_RIG, write_fast_rig
from harness import NoDisplay, TimedDriver, timed_cts_run
from mcap.writer import CompressionType, Writer

from campaign.log import SAMPLE, LogWriter, encode_sample
from campaign.planning import Approach, open_inputs, plan_matrix
from campaign.runner import AutoOperator, RunOptions, Session
from drivers.host import HostDriver
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams


class FsyncTimer:
    """Times os.fsync, the disk's share of a durable decision."""

    def __init__(self) -> None:
        self._fsync = os.fsync
        self.reset()
        os.fsync = self._timed

    def reset(self) -> None:
        self.calls, self.total_s = 0, 0.0

    def _timed(self, fd: int) -> None:
        t0 = time.perf_counter()
        self._fsync(fd)
        self.total_s += time.perf_counter() - t0
        self.calls += 1

    @property
    def per_call_s(self) -> float:
        return self.total_s / max(1, self.calls)


FSYNC = FsyncTimer()


def matrix_text(n: int) -> str:
    side = math.ceil(math.sqrt(n))
    return f"""\
campaign: bench-runner
rig: {FAST_RIG}
defaults: {{settle_s: 0}}
runs:
  - id: B
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - grid:
          x_mm: {{start: 20, stop: {20 + 2 * (side - 1)}, step: 2}}
          y_mm: {{start: -20, stop: {-20 - 1 * (side - 1)}, step: -1}}
          alpha_deg: 0
"""


def runner_overhead(n: int, folder: Path, approach: int) -> tuple[float, float, int]:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"m{approach}.yaml"
    path.write_text(matrix_text(n))
    write_fast_rig(folder)
    inputs = open_inputs(path, None)
    plan = plan_matrix(inputs.matrix, inputs.rig)
    rig = inputs.rig
    driver = HostDriver(sim_link(rig, math.inf, SimParams(initial_mm=rig.park_mm)), rig)
    driver.connect()
    driver.home().wait(timeout_s=10)
    options = RunOptions(approach=Approach(approach))
    timed = TimedDriver(driver)
    with LogWriter(folder / f"run{approach}.mcap") as log:
        session = Session(
            inputs=inputs,
            plan=plan,
            driver=timed,
            log=log,
            operator=AutoOperator(),
            display=NoDisplay(),
            options=options,
        )
        t0 = time.perf_counter()
        outcome = session.run()
        elapsed = time.perf_counter() - t0
    driver.close()
    n_points = len(plan.points)
    return elapsed / n_points, (elapsed - timed.inside_s) / n_points, outcome.accepted


def cli_seconds(n: int, folder: Path) -> tuple[float, float]:
    """Wall and CPU time (user + system) of a whole `cts run --yes` process on a zero-time
    rig, logging on. The CPU time leaves out the waits for fsync."""
    write_fast_rig(folder)
    matrix = folder / f"cli{n}.yaml"
    matrix.write_text(matrix_text(n))
    log = folder / f"cli{n}-{time.monotonic_ns()}.mcap"
    return timed_cts_run(matrix, log)


def cli_per_point(folder: Path, rounds: int = 5) -> None:
    """The command line's cost per point: 1,000 against 10 points, the best of `rounds`
    of each, taken in turn (this machine's speed drifts from one second to the next)."""
    best = {10: (math.inf, math.inf), 1000: (math.inf, math.inf)}
    for _ in range(rounds):
        for n in best:
            wall, cpu = cli_seconds(n, folder)
            best[n] = (min(best[n][0], wall), min(best[n][1], cpu))
    wall_pt = (best[1000][0] - best[10][0]) / 990
    cpu_pt = (best[1000][1] - best[10][1]) / 990
    print(
        f"cts run --yes through the command line: 10 points {best[10][0]:.2f} s, 1,000 points "
        f"{best[1000][0]:.2f} s, {wall_pt * 1e3:.2f} ms per point (target <= 1.5 ms: "
        f"{'met' if wall_pt <= 1.5e-3 else 'NOT met'}); of it CPU {cpu_pt * 1e3:.2f} ms, "
        f"the rest mostly the fsync of each decision"
    )


def logger_rate(folder: Path, n: int = 200_000) -> tuple[float, float]:
    """Sample messages per second through LogWriter, and through the plain mcap Writer
    (the peer: no durability, no live view) on the same messages."""
    data = [
        encode_sample("R01", 3, 1, "move", c, (c[0] / 200.0, 0.1, -2.5))
        for c in ((2000 + i % 100, 32768, 32000) for i in range(1000))
    ]
    with LogWriter(folder / "rate.mcap") as log:
        t0 = time.perf_counter()
        for i in range(n):
            log.write(SAMPLE, data[i % 1000])
        ours = n / (time.perf_counter() - t0)
    with open(folder / "plain.mcap", "wb") as f:
        plain = Writer(f, compression=CompressionType.LZ4)
        plain.start(profile="cts", library="bench")
        schema = plain.register_schema("cts.PotSample", "jsonschema", b"{}")
        channel = plain.register_channel(SAMPLE.topic, "json", schema)
        t0 = time.perf_counter()
        for i in range(n):
            t = time.time_ns()
            plain.add_message(channel, log_time=t, data=data[i % 1000], publish_time=t, sequence=i)
        peer = n / (time.perf_counter() - t0)
        plain.finish()
    return ours, peer


def main(n: int = 400) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for approach, label in ((1, "with backlash compensation"), (0, "straight moves")):
            best = min(
                (runner_overhead(n, folder / f"{approach}-{k}", approach) for k in range(3)),
                key=lambda r: r[1],
            )
            total, own, accepted = best
            verdict = "met" if own <= 1e-3 else "NOT met"
            print(
                f"runner, {label}: {accepted} points; per point {total * 1e3:.3f} ms in all, "
                f"{(total - own) * 1e3:.3f} ms inside the driver and simulated rig, "
                f"{own * 1e3:.3f} ms the runner's own with logging (an fsync takes "
                f"{FSYNC.per_call_s * 1e3:.3f} ms here) (target <= 1 ms: {verdict})"
            )
            FSYNC.reset()
        cli_per_point(folder)
        rate, peer = logger_rate(folder)
        print(
            f"logger: {rate:,.0f} sample messages per second "
            f"(target >= 100,000: {'met' if rate >= 1e5 else 'NOT met'}); the plain mcap "
            f"Writer {peer:,.0f} per second, {rate / peer:.2f}x of it"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 400)

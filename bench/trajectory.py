"""A captive trajectory's cost, through the `cts` command (issue 22).

Run: python bench/trajectory.py [ROUNDS]

Targets:
- cts's own cost per trajectory step, over the motion, settle and DAQ time: at most
  5 ms. Measured on a zero-time rig (bench/fast_rig.py: the ttp rig with movers a
  million times faster) with no settle time on `sim:inf`, so that the rig's motion
  and settling take no wall time, and the DAQ a `cts daq-sim` process over TCP: the
  whole `cts run --yes` process flying a long trajectory against a short one (the
  best of ROUNDS of each, taken in turn), the difference divided by the difference in
  rig poses, less the DAQ's own time per pose (the conditions and acquire steps'
  `duration_s` in the log). The fsync of each pose's durable record is part of it, as
  is its CPU share, printed beside it.
- Beside it, in this process (as bench/runner.py does for points): the same long
  trajectory's time per rig pose split into the runner's own, the time inside the
  driver and the simulated rig, the DAQ's, and the fsync of each record (on its thread).
- A 200-step trajectory on `sim:inf` finishes in under 5 s: the whole `cts run --yes`
  process on the ttp rig as it is (its movers' speeds, settle 0.2 s of rig time, a
  simulated DAQ over TCP), the trajectory flown with `ab2` (one rig pose a step) and,
  for comparison, `rk4` (four).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fast_rig import FAST_RIG, write_fast_rig
from harness import NoDisplay, TimedDriver, timed_cts_run

from campaign.log import ACQUISITION, CONDITIONS, TRAJECTORY, read_log

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE = ROOT / "campaign" / "demo" / "trajectory-demo.yaml"


def matrix(
    folder: Path, name: str, where: str, method: str, dt_s: float, time_s: float, fast: bool
) -> Path:
    """The demo's trajectory: no end but time (the floor far away: a weightless store
    with no ejector drifts slowly), `method` in steps of `dt_s` up to `time_s`."""
    text = TEMPLATE.read_text().replace("127.0.0.1:7600", where)
    text = re.sub(r"method: \w+", f"method: {method}", text)
    text = text.replace("dt_s: 0.01", f"dt_s: {dt_s}").replace("time_s: 0.6", f"time_s: {time_s}")
    text = text.replace("margin_mm: 1", "margin_mm: 0")
    if fast:
        write_fast_rig(folder)
        text = text.replace("rig: ttp", f"rig: {FAST_RIG}").replace("settle_s: 0.2", "settle_s: 0")
    path = folder / name
    path.write_text(text)
    return path


def flown(log: Path) -> tuple[int, float, str]:
    """Rig poses flown, the DAQ's time in all (seconds), and how the trajectory ended."""
    raw = read_log(log)
    steps = [r for r in raw.decode(TRAJECTORY.topic) if r["kind"] == "step"]
    ends = [r["reason"] for r in raw.decode(TRAJECTORY.topic) if r["kind"] == "end"]
    daq = sum(a["duration_s"] for a in raw.decode(ACQUISITION.topic) if a["phase"] == "done")
    daq += sum(
        c.get("duration_s", 0.0)
        for c in raw.decode(CONDITIONS.topic)
        if c.get("kind") == "measured"
    )
    return len(steps), daq, ends[0] if ends else "not ended"


def daq_server() -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "campaign", "daq-sim", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    return proc, line.split("listening on ")[1].split()[0]


def per_step(folder: Path, where: str, rounds: int) -> None:
    short = matrix(folder, "short.yaml", where, "ab2", 0.002, 0.02, fast=True)
    long = matrix(folder, "long.yaml", where, "ab2", 0.002, 0.4, fast=True)
    best: dict[str, tuple[float, float, int, float]] = {}
    for k in range(rounds):
        for name, path in (("short", short), ("long", long)):
            log = folder / f"{name}-{k}.mcap"
            wall, cpu = timed_cts_run(path, log)
            poses, daq, _ = flown(log)
            if name not in best or wall - daq < best[name][0] - best[name][3]:
                best[name] = (wall, cpu, poses, daq)
    (ws, cs, ps, ds), (wl, cl, pl, dl) = best["short"], best["long"]
    n = pl - ps
    own = ((wl - dl) - (ws - ds)) / n
    cpu = (cl - cs) / n
    daq = (dl - ds) / n
    print(
        f"cts run --yes, zero-time rig, settle 0, TCP DAQ: {ps} rig poses in {ws:.2f} s, "
        f"{pl} in {wl:.2f} s; per rig pose {own * 1e3:.2f} ms of cts's own beyond the DAQ's "
        f"{daq * 1e3:.2f} ms (target <= 5 ms: {'met' if own <= 5e-3 else 'NOT met'}); of it "
        f"CPU {cpu * 1e3:.2f} ms, the rest mostly the fsync of each pose's record"
    )


def in_process(folder: Path, where: str) -> None:
    """The long trajectory in this process: the runner's own time per pose, beside the
    driver's, the DAQ's and the fsync's."""
    import os

    from campaign.log import LogWriter
    from campaign.planning import open_inputs, plan_matrix
    from campaign.runner import AutoOperator, RunOptions, Session
    from drivers.host import HostDriver
    from drivers.sim.local import sim_link
    from drivers.sim.model import SimParams

    fsync_s = [0.0]
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        t0 = time.perf_counter()
        real_fsync(fd)
        fsync_s[0] += time.perf_counter() - t0

    inputs = open_inputs(matrix(folder, "inproc.yaml", where, "ab2", 0.002, 0.4, fast=True), None)
    rig = inputs.rig
    driver = HostDriver(sim_link(rig, math.inf, SimParams(initial_mm=rig.park_mm)), rig)
    driver.connect()
    driver.home().wait(timeout_s=10)
    timed = TimedDriver(driver)
    log_path = folder / "inproc.mcap"
    os.fsync = fsync
    try:
        with LogWriter(log_path) as log:
            session = Session(
                inputs=inputs,
                plan=plan_matrix(inputs.matrix, rig),
                driver=timed,  # type: ignore[arg-type]
                log=log,
                operator=AutoOperator(simulator=True),
                display=NoDisplay(),  # type: ignore[arg-type]
                options=RunOptions(),
            )
            t0, c0 = time.perf_counter(), time.thread_time()
            session.run()
            wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    finally:
        os.fsync = real_fsync
        driver.close()
    poses, daq, _ = flown(log_path)
    own = wall - timed.inside_s - daq
    print(
        f"in this process, {poses} rig poses: per pose {wall / poses * 1e3:.2f} ms in all, "
        f"{timed.inside_s / poses * 1e3:.2f} ms inside the driver and simulated rig, "
        f"{daq / poses * 1e3:.2f} ms the DAQ's, {own / poses * 1e3:.2f} ms the runner's own "
        f"(its thread's CPU {cpu / poses * 1e3:.2f} ms, the driver's included); the fsync "
        f"of each record {fsync_s[0] / poses * 1e3:.2f} ms on its thread"
    )


def two_hundred_steps(folder: Path, where: str) -> None:
    for method, fast in (("ab2", False), ("rk4", False), ("ab2", True)):
        rig = "zero-time rig" if fast else "ttp rig"
        path = matrix(folder, f"s200-{method}-{fast}.yaml", where, method, 0.001, 0.2, fast=fast)
        log = folder / f"s200-{method}-{fast}.mcap"
        wall, cpu = timed_cts_run(path, log)
        poses, daq, ended = flown(log)
        verdict = "met" if wall < 5.0 else "NOT met"
        print(
            f"200-step trajectory ({method}), {rig} on sim:inf: {poses} rig poses in "
            f"{wall:.2f} s (CPU {cpu:.2f} s), the DAQ {daq:.2f} s of it (target < 5 s: "
            f"{verdict}); ended: {ended}"
        )


def main(rounds: int = 3) -> None:
    proc, where = daq_server()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            per_step(Path(tmp), where, rounds)
            in_process(Path(tmp), where)
            two_hundred_steps(Path(tmp), where)
    finally:
        proc.terminate()
        proc.communicate(timeout=10)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)

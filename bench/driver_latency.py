"""Driver latency and polling: each backend against the firmware simulator.

Run: python bench/driver_latency.py [N]
Prints, per backend, the command-to-acknowledgement round trip (median and
99th percentile over N heartbeats) and whether status polling holds 100 Hz for
3 s while a move runs without falling behind (on an absolute schedule, no poll
ends more than one period after it was due). The firmware simulators run in
this process, so they share its interpreter lock with the host: real firmware
only makes the host's side lighter.
"""

from __future__ import annotations

import statistics
import sys
import time
from contextlib import ExitStack
from pathlib import Path

# This file is named like the `drivers` package: keep its folder off the import path.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from cts_core.steps import StepTargets  # noqa: E402
from drivers.can.firmware import CanFirmwareServer  # noqa: E402
from drivers.host import HostDriver  # noqa: E402
from drivers.messages import Command, Op  # noqa: E402
from drivers.serial.servers import PtyServer, TcpServer  # noqa: E402
from drivers.sim.clock import ScaledClock  # noqa: E402
from drivers.sim.link import SimLink  # noqa: E402
from drivers.sim.local import sim_device  # noqa: E402
from drivers.uri import make_driver  # noqa: E402
from schemas.rig import load_rig  # noqa: E402

RIG = load_rig("ttp")
RATE_HZ = 100.0
POLL_S = 3.0


def open_backend(kind: str, stack: ExitStack) -> HostDriver:
    clock = ScaledClock(1.0)
    device = sim_device(RIG, clock, heartbeat_timeout_s=0.5)
    if kind == "sim (in-process)":
        return HostDriver(SimLink(device, clock), RIG)
    if kind == "serial, pty":
        server = stack.enter_context(PtyServer(device))
        return make_driver(f"serial:{server.device_path}", RIG)
    if kind == "serial, tcp":
        server = stack.enter_context(TcpServer(device, 0))
        return make_driver(f"serial:socket://127.0.0.1:{server.port}", RIG)
    stack.enter_context(CanFirmwareServer(device, "virtual", "bench"))
    return make_driver("can:virtual:bench", RIG)


def round_trips_ms(driver: HostDriver, n: int) -> list[float]:
    times = []
    command = Command(Op.HEARTBEAT)
    for _ in range(n):
        t0 = time.perf_counter()
        driver._transact(command)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def poll_at_rate(driver: HostDriver) -> tuple[float, float, float]:
    """Polls on a fixed 100 Hz schedule: achieved rate, worst lag behind it, worst poll (ms).

    The schedule is absolute, so a late poll must be caught up; falling behind
    shows as a lag that grows past one period.
    """
    period = 1.0 / RATE_HZ
    n = int(POLL_S * RATE_HZ)
    lag, worst = 0.0, 0.0
    t0 = time.perf_counter()
    start = t0
    for k in range(n):
        due = t0 + k * period
        pause = due - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
        start = time.perf_counter()
        driver.status()
        end = time.perf_counter()
        worst = max(worst, end - start)
        lag = max(lag, end - due)
    return (n - 1) / (start - t0), lag * 1e3, worst * 1e3


def main(n: int = 2000) -> None:
    print(f"round trip over {n} heartbeats; status polling at {RATE_HZ:g} Hz for {POLL_S:g} s")
    print(
        f"{'backend':18} {'median ms':>10} {'p99 ms':>8} {'poll Hz':>8} {'max lag ms':>11} "
        f"{'worst ms':>9}  100 Hz sustained"
    )
    for kind in ("sim (in-process)", "serial, pty", "serial, tcp", "can, virtual"):
        with ExitStack() as stack:
            driver = open_backend(kind, stack)
            driver.connect()
            stack.callback(driver.close)
            driver.home().wait(timeout_s=5)
            times = sorted(round_trips_ms(driver, n))
            median = statistics.median(times)
            p99 = times[min(len(times) - 1, int(0.99 * len(times)))]
            driver.move_to(StepTargets(20000, 4000, 4000))  # poll while it moves
            rate, lag_ms, worst = poll_at_rate(driver)
            ok = "yes" if lag_ms < 1e3 / RATE_HZ and rate >= 0.99 * RATE_HZ else "NO"
            print(
                f"{kind:18} {median:10.3f} {p99:8.3f} {rate:8.1f} {lag_ms:11.3f} {worst:9.3f}  {ok}"
            )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2000)

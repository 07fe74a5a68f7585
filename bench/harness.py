"""What the benchmarks that time `cts` share: the whole `cts run --yes` process timed; for
those that time the runner in their own process, a driver wrapper that counts the time
inside the driver, and a display that shows nothing."""

from __future__ import annotations

import resource
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def timed_cts_run(matrix: Path, log: Path) -> tuple[float, float]:
    """Wall and CPU time (user + system) of a whole `cts run MATRIX --driver sim:inf --yes`
    process, logging to `log` (the installed `cts`, as a user runs it). The CPU time leaves
    out the waits for fsync."""
    cts = shutil.which("cts") or "cts"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [cts, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


class NoDisplay:
    """campaign.runner.display.Display's every method, none of them drawing."""

    def message(self, text: str) -> None: ...
    def point_started(self, *args: object) -> None: ...
    def sample(self, *args: object) -> None: ...
    def point_measured(self, result: object) -> None: ...
    def close(self) -> None: ...

    @contextmanager
    def running(self, what: str, timeout_s: float) -> Iterator[None]:
        yield


class TimedDriver:
    """Wraps a driver: the time spent inside it (and the simulated rig behind it)."""

    def __init__(self, driver: object) -> None:
        self._driver = driver
        self.inside_s = 0.0

    def __getattr__(self, name: str) -> object:
        attr = getattr(self._driver, name)
        if not callable(attr):
            return attr

        def timed(*args: object, **kwargs: object) -> object:
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                self.inside_s += time.perf_counter() - t0

        return timed

"""Shared pieces of the captive-trajectory tests: a fast rig, the demo's matrix edited, a
simulated DAQ in this process, and the trajectory read back from a log."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any

from campaign.daq import serve_tcp, simulated_reply
from campaign.log import TRAJECTORY, read_log
from campaign.runner.start import TRAJECTORY_DEMO_DAQ, TRAJECTORY_DEMO_MATRIX
from schemas.rig import BUILTIN_DIR


def fast_rig_text() -> str:
    """The ttp rig with movers a million times faster: moves take no rig time, so a test
    flies a trajectory in well under a second of samples (bench/runner.py does the same)."""
    text = (BUILTIN_DIR / "ttp.yaml").read_text()
    text = text.replace("max_speed_mm_s: 5 ", "max_speed_mm_s: 1000000 ")
    return text.replace("max_accel_mm_s2: 20 ", "max_accel_mm_s2: 1000000000000 ")


def write_matrix(folder: Path, where: str, fast: bool = True, **edits: str) -> Path:
    """The demo's trajectory matrix in `folder`, its DAQ at `where`; `edits` replace a
    field's value (method=rk4, dt_s=0.02, time_s=0.2, margin_mm=0, ...) or, for a key
    holding a space, a whole text (`**{"old text": "new text"}`)."""
    text = TRAJECTORY_DEMO_MATRIX.read_text().replace(TRAJECTORY_DEMO_DAQ, where)
    if fast:
        (folder / "fast.yaml").write_text(fast_rig_text())
        text = text.replace("rig: ttp", "rig: fast.yaml").replace("settle_s: 0.2", "settle_s: 0")
    for key, value in edits.items():
        if " " in key or "\n" in key:
            assert key in text, key
            text = text.replace(key, value)
        else:
            text, n = re.subn(rf"\b{key}: [^,}}\n]+", f"{key}: {value}", text)
            assert n == 1, key
    path = folder / "trajectory.yaml"
    path.write_text(text)
    return path


@contextmanager
def simulated_daq(pose: str = "measured") -> Iterator[str]:
    """The simulated DAQ served over TCP from this process: its HOST:PORT."""
    server, where = serve_tcp(responder=partial(simulated_reply, pose=pose))
    try:
        yield where
    finally:
        server.shutdown()
        server.server_close()


@contextmanager
def daq_process(pose: str = "measured") -> Iterator[str]:
    """The simulated DAQ served by `cts daq-sim` in a process of its own (it outlives a
    `cts` killed in a test): its HOST:PORT."""
    daq = subprocess.Popen(
        [sys.executable, "-m", "campaign", "daq-sim", "--port", "0", "--pose", pose],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert daq.stdout is not None
        yield daq.stdout.readline().split("listening on ")[1].split()[0]
    finally:
        daq.terminate()
        daq.communicate(timeout=10)


def records(*logs: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The /cts/trajectory step records of these logs in order, and their end records."""
    steps, ends = [], []
    for log in logs:
        for r in read_log(log).decode(TRAJECTORY.topic):
            (ends if r["kind"] == "end" else steps).append(r)
    return steps, ends

"""What an acquisition costs per point, with a DAQ that answers at once.

Run: python bench/acquisition.py [POINTS] [REPEATS]   (default 225 points, 5 runs each)
Target (issue 15): an acquisition that answers at once adds at most 5 ms per
point (a process start).

The whole `cts run --yes --driver sim:inf` command line is timed as a user runs
it, on the same matrix with and without `acquire:` (settle_s 0, and the ttp rig
with movers a million times faster, bench/fast_rig.py, so that few samples are
taken and what differs is the acquisition: the DAQ's process start, its request
and reply, and the two durable /cts/acquisition records); the best of REPEATS runs of each.
The DAQ is `echo` printing one JSON object. Then `run_step` alone, in process,
the median of 200 calls: the process start and exchange without the log.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fast_rig import FAST_RIG, write_fast_rig

from campaign.daq import run_step
from campaign.log import read_log
from schemas.expand import Origin, StepSpec

REPLY = '{"status": "ok", "values": {"normal_force_N": 1.5}, "message": "instant"}'


def matrix_text(n: int, acquire: bool) -> str:
    side = math.ceil(math.sqrt(n))
    step = f"  acquire: {{command: [echo, '{REPLY}'], timeout_s: 5}}\n" if acquire else ""
    return f"""\
campaign: bench-acquisition
rig: {FAST_RIG}
defaults:
  settle_s: 0
{step}runs:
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


def cli_run_s(folder: Path, acquire: bool, n: int, k: int) -> float:
    matrix = folder / f"m-{acquire}.yaml"
    matrix.write_text(matrix_text(n, acquire))
    log = folder / f"run-{acquire}-{k}.mcap"
    t0 = time.perf_counter()
    done = subprocess.run(
        [
            sys.executable,
            "-P",  # the current directory is not importable (issue 26, item 13)
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--yes",
            "--log",
            str(log),
        ],
        capture_output=True,
        text=True,
        check=False,
        cwd=folder,
    )
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"cts run failed: {done.stderr}")
    return elapsed


def points_of(n: int) -> int:
    return math.ceil(math.sqrt(n)) ** 2


def step_alone_s(folder: Path, calls: int = 200) -> tuple[float, float]:
    spec = StepSpec(
        "acquire", ("echo", REPLY), "", 5.0, "every-attempt", False, folder, Origin("bench", 1, 1)
    )
    request = {"run": "B", "index": 1, "attempt": 1, "mach": 0.8, "pressure_bar": 1.0}
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        out = run_step(spec, request)
        times.append(time.perf_counter() - t0)
        assert out.ok, out.problem
    return statistics.median(times), min(times)


def main(n: int = 225, repeats: int = 5) -> None:
    points = points_of(n)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_fast_rig(folder)
        runs: dict[bool, list[float]] = {False: [], True: []}
        for k in range(repeats):  # interleaved: both see the same load on the machine
            for acquire in (False, True):
                runs[acquire].append(cli_run_s(folder, acquire, n, k))
        best = {acquire: min(times) for acquire, times in runs.items()}
        alone, alone_min = step_alone_s(folder)
        logged = [
            a["duration_s"]
            for a in read_log(folder / "run-True-0.mcap").decode("/cts/acquisition")
            if a["phase"] == "done"
        ]
    added = (best[True] - best[False]) / points
    verdict = "met" if added <= 5e-3 else "NOT met"
    print(
        f"cts run --yes, {points} points on sim:inf, best of {repeats}: "
        f"{best[False] * 1e3 / points:.2f} ms per point without acquire, "
        f"{best[True] * 1e3 / points:.2f} ms with (whole process, start-up incl.)"
    )
    print(
        f"an instant acquisition adds {added * 1e3:.2f} ms per point "
        f"(target <= 5 ms: {verdict}); run_step alone (process start, request, reply): "
        f"{alone * 1e3:.2f} ms median, {alone_min * 1e3:.2f} ms best; in the log, "
        f"{statistics.median(logged) * 1e3:.2f} ms median per acquisition"
    )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))

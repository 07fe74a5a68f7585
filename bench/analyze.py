"""Loading a one-hour campaign log into DataFrames: campaign.analysis.load against the plain way.

Run: python bench/analyze.py
Targets (issue 7): at most 2 s, at least 2x faster than the plain way in the same run
(mcap's reader, json.loads per message, DataFrames built from the dicts), under 500 MB.

The log is written synthetically with campaign.log.writer.LogWriter and the real
channels: 1000 points of a one-hour campaign, 50 Hz potentiometer samples while
moving and settling (180,000 samples, each with its /cts/pose message as the
runner writes them), one move command and one decision per point, the run
matrix and rig attached so that the plan is rebuilt as in `cts analyze`.
Peak memory is the resident set (ru_maxrss) of a fresh process doing one load.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from mcap.reader import make_reader

from campaign.analysis import load
from campaign.log import COMMAND, POINT, POSE_TRANSFORM, SAMPLE, LogWriter
from schemas.rig import load_rig_file

HOUR_S = 3600.0
SAMPLE_HZ = 50.0
POINTS = 1000
MATRIX = """\
campaign: bench-hour
runs:
  - id: G
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 1.5
    points:
      - grid:
          x_mm: {start: 0, stop: 90, step: 10}
          y_mm: {start: 0, stop: -90, step: -10}
          alpha_deg: [-2, -1.5, -1, -0.5, 0, 0.5, 1, 1.5, 2, 2.5]
"""


def write_hour_log(path: Path) -> int:
    """The synthetic log; returns the number of samples."""
    _, rig_path, rig_text = load_rig_file("ttp")
    per_point = int(HOUR_S * SAMPLE_HZ / POINTS)  # 180 samples: 3.6 s of moving and settling
    period_ns = int(1e9 / SAMPLE_HZ)
    t = 1_800_000_000 * 10**9
    with LogWriter(path) as log:
        log.metadata(
            "cts",
            {
                "campaign": "bench-hour",
                "points": str(POINTS),
                "resumes": "",
                "order": "as-written",
                "rig": "ttp",
            },
        )
        log.attach("matrix/bench.yaml", MATRIX.encode())
        log.attach(f"rig/{rig_path.name}", rig_text.encode())
        for i in range(1, POINTS + 1):
            x, y, a = 10.0 * ((i - 1) // 100), -10.0 * (((i - 1) // 10) % 10), 0.5 * (i % 10) - 2
            log.write(
                COMMAND,
                {
                    "kind": "move",
                    "run": "G",
                    "index": i,
                    "attempt": 1,
                    "dx_steps": i,
                    "dyf_steps": -i,
                    "dym_steps": i,
                },
                t,
            )
            for k in range(per_point):
                t += period_ns
                mm = (x + 0.001 * k, y - 0.001 * k, y + 0.002 * k)
                log.write(
                    SAMPLE,
                    {
                        "run": "G",
                        "index": i,
                        "attempt": 1,
                        "phase": "move" if k < per_point // 2 else "settle",
                        "dx_counts": 2000 + round(mm[0] * 200),
                        "dyf_counts": 32768 + round(mm[1] * 300),
                        "dym_counts": 32768 + round(mm[2] * 300),
                        "dx_mm": mm[0],
                        "dyf_mm": mm[1],
                        "dym_mm": mm[2],
                    },
                    t,
                )
                half = math.radians(a) / 2
                log.write(
                    POSE_TRANSFORM,
                    {
                        "timestamp": {"sec": t // 10**9, "nsec": t % 10**9},
                        "parent_frame_id": "cts_model_frame",
                        "child_frame_id": "store",
                        "translation": {"x": x / 1000, "y": y / 1000, "z": 0.0},
                        "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
                    },
                    t,
                )
            pose = {"x_mm": x, "y_mm": y, "alpha_deg": a, "dx_mm": x, "dyf_mm": y, "dym_mm": y}
            measured = {k: v + 0.001 for k, v in pose.items()}
            log.write(
                POINT,
                {
                    "run": "G",
                    "index": i,
                    "repeat": 1,
                    "point": i,
                    "attempt": 1,
                    "decision": "accepted",
                    "mach": 0.8,
                    "pressure_bar": 1.0,
                    "theta_deg": 0.0,
                    "commanded": pose,
                    "measured": measured,
                    "error": {k: measured[k] - pose[k] for k in pose},
                    "in_tolerance": True,
                    "note": "",
                    "operator": "bench",
                    "reason": "",
                    "move_s": 1.8,
                    "settle_s": 1.5,
                },
                t,
            )
    return POINTS * per_point


def plain_load(path: Path) -> dict[str, pd.DataFrame]:
    """The plain way: mcap's reader, json.loads per message, frames from the dicts."""
    rows: dict[str, list] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            d = json.loads(message.data)
            d["log_time_ns"] = message.log_time
            rows.setdefault(channel.topic, []).append(d)
    return {
        "points": pd.json_normalize(rows.get(POINT.topic, []), sep="_"),
        "samples": pd.DataFrame(rows.get(SAMPLE.topic, [])),
        "events": pd.DataFrame(rows.get("/cts/event", [])),
    }


def peak_rss_mb() -> float:
    """This process's peak resident set. VmHWM, unlike ru_maxrss, does not inherit the
    parent's peak across fork and exec (Linux); ru_maxrss elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _peak_mb(method: str, path: Path) -> tuple[float, float]:
    """Peak resident memory of a fresh process doing one load, and its part over the imports."""
    call = (
        f"b.load([Path({str(path)!r})])"
        if method == "loader"
        else (f"b.plain_load(Path({str(path)!r}))")
    )
    code = (
        "import sys; from pathlib import Path; sys.path.insert(0, 'bench');"
        "import analyze as b; before = b.peak_rss_mb();"
        f"{call}; print(b.peak_rss_mb(), before)"
    )
    out = subprocess.run(
        [sys.executable, "-P", "-c", code],  # -P: only bench/ named, not the cwd
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).parent.parent,
    )
    peak, before = (float(v) for v in out.stdout.split())
    return peak, peak - before


def _best_of(n: int, fn) -> float:
    times = []
    for _ in range(n):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.mcap"
        start = time.perf_counter()
        samples = write_hour_log(path)
        print(
            f"one-hour log: {samples:,} samples (+ as many poses), {POINTS} decisions, "
            f"{path.stat().st_size / 1e6:.1f} MB, written in {time.perf_counter() - start:.1f} s"
        )
        data = load([path])
        assert len(data.samples) == samples and len(data.points) == POINTS
        assert data.plan is not None, data.context.note
        plain = plain_load(path)
        assert len(plain["samples"]) == samples
        assert (plain["samples"]["dx_mm"].to_numpy() == data.samples["dx_mm"].to_numpy()).all()
        mine_s = _best_of(3, lambda: load([path]))
        plain_s = _best_of(2, lambda: plain_load(path))
        peak_mb, added_mb = _peak_mb("loader", path)
        plain_peak_mb, plain_added_mb = _peak_mb("plain", path)
    print(f"campaign.analysis.load (frames and the plan rebuilt): {mine_s:.2f} s (target <= 2 s)")
    print(f"plain way (mcap reader, json.loads each, DataFrame): {plain_s:.2f} s")
    print(f"speed-up: {plain_s / mine_s:.1f}x (target >= 2x)")
    print(
        f"peak memory of a process loading the log: {peak_mb:.0f} MB ({added_mb:.0f} MB over "
        f"its imports; target < 500 MB); the plain way {plain_peak_mb:.0f} MB "
        f"({plain_added_mb:.0f} MB)"
    )
    ok = mine_s <= 2.0 and plain_s / mine_s >= 2.0 and peak_mb < 500
    print("targets met" if ok else "TARGETS MISSED")


if __name__ == "__main__":
    main()

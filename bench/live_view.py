"""What the live view costs a campaign, through the `cts` command, whole process.

Run: python bench/live_view.py [POINTS]
Target (issue 14): with one real WebSocket client receiving and a second one subscribed
that never reads, `cts run --yes --live` costs at most 1 ms per point more than without.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from runner import matrix_text

CLIENT = Path(__file__).resolve().parent.parent / "tests" / "live_client.py"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_s(folder: Path, n: int, live: bool) -> float:
    matrix = folder / f"m{n}.yaml"
    matrix.write_text(matrix_text(n))
    log = folder / f"run-{time.monotonic_ns()}.mcap"
    cts = shutil.which("cts") or "cts"
    extra: list[str] = []
    client = None
    if live:
        port = free_port()
        client = subprocess.Popen(
            [sys.executable, str(CLIENT), str(port)], stdout=subprocess.DEVNULL
        )
        extra = ["--live", f"127.0.0.1:{port}"]
    t0 = time.perf_counter()
    command = [cts, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    subprocess.run([*command, *extra], check=True, **quiet)  # type: ignore[call-overload]
    elapsed = time.perf_counter() - t0
    if client is not None:
        client.wait(timeout=60)
    return elapsed


def main(n: int = 100) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        plain = min(run_s(folder, n, False) for _ in range(3))
        live = min(run_s(folder, n, True) for _ in range(3))
    cost = (live - plain) / n * 1e3  # the live server's start-up included, spread over n
    print(
        f"cts run --yes, {n} points: {plain:.2f} s without --live, {live:.2f} s with a "
        f"receiving and a stalled viewer: {cost:+.2f} ms per point "
        f"(target <= 1 ms: {'met' if cost <= 1.0 else 'NOT met'})"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)

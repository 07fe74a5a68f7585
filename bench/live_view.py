"""What the live view costs a campaign, through the `cts` command, whole process.

Run: python bench/live_view.py [POINTS]
Target (issue 14): with one real WebSocket client receiving and a second one subscribed
that never reads, `cts run --yes --live` costs at most 1 ms per point more than without.
Issue 26 (item 15): a client looping subscribe/unsubscribe on /cts/markers and /cts/scene
for the whole campaign costs it no more than that either (it took 15.6 s for 200 points
instead of 4.8 s before the server bounded what one client can cost).
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fast_rig import write_fast_rig
from runner import matrix_text

CLIENT = Path(__file__).resolve().parent.parent / "tests" / "live_client.py"
CHURN = Path(__file__).resolve().parent.parent / "tests" / "live_churn_client.py"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


BUSY = "import time\nend = time.monotonic() + 60\nwhile time.monotonic() < end: pass\n"


def run_s(folder: Path, n: int, live: bool, churn: bool = False, busy: bool = False) -> float:
    """The whole `cts run` of n points; live: with --live and a client (churn: the hostile
    one); busy: beside a plain busy loop (what the hostile client costs by itself)."""
    matrix = folder / f"m{n}.yaml"
    matrix.write_text(matrix_text(n))
    write_fast_rig(folder)  # the rig the bench matrix names
    log = folder / f"run-{time.monotonic_ns()}.mcap"
    cts = shutil.which("cts") or "cts"
    extra: list[str] = []
    client = None
    if busy:
        client = subprocess.Popen([sys.executable, "-c", BUSY])
    if live:
        port = free_port()
        client = subprocess.Popen(
            [
                sys.executable,
                *((str(CHURN), str(port), "30") if churn else (str(CLIENT), str(port))),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        extra = ["--live", f"127.0.0.1:{port}"]
    t0 = time.perf_counter()
    command = [cts, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    subprocess.run([*command, *extra], check=True, **quiet)  # type: ignore[call-overload]
    elapsed = time.perf_counter() - t0
    if client is not None:
        client.kill() if churn or busy else client.wait(timeout=60)
        client.wait(timeout=60)
    return elapsed


def main(n: int = 100) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        plain = min(run_s(folder, n, False) for _ in range(3))
        live = min(run_s(folder, n, True) for _ in range(3))
        busy = min(run_s(folder, n, False, busy=True) for _ in range(3))
        churn = min(run_s(folder, n, True, churn=True) for _ in range(3))
    print(f"cts run --yes, {n} points beside a plain busy loop: {busy:.2f} s")
    for what, took, base in (
        ("a receiving and a stalled viewer", live, plain),
        ("a viewer looping subscribe/unsubscribe on /cts/markers and /cts/scene", churn, busy),
    ):
        cost = (took - base) / n * 1e3  # the live server's start-up included, spread over n
        print(
            f"cts run --yes, {n} points: {took:.2f} s with {what}, against {base:.2f} s "
            f"without --live (and as busy beside): {cost:+.2f} ms per point "
            f"(target <= 1 ms: {'met' if cost <= 1.0 else 'NOT met'})"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)

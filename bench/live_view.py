"""What the live view costs a campaign, through the `cts` command, whole process.

Run: python bench/live_view.py [POINTS]
Target (issue 14): with one real WebSocket client receiving and a second one subscribed
that never reads, `cts run --yes --live` costs at most 1 ms per point more than without
(the slope over n and 4n points; what a campaign pays once is printed apart).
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

from campaign.log.live import LINGER_S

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
    """Each case at n and at 4n points (best of 3 each): the cost per point is the slope,
    (t(4n) - t(n)) / 3n, so that what a campaign pays once (the server's start, the
    close's last send and linger) is printed apart from what each point costs."""
    cases = {
        "plain": {"live": False},
        "live": {"live": True},
        "busy": {"live": False, "busy": True},
        "churn": {"live": True, "churn": True},
    }
    took: dict[tuple[str, int], float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, options in cases.items():
            for size in (n, 4 * n):
                took[name, size] = min(run_s(folder, size, **options) for _ in range(3))

    def per_point_ms(name: str) -> float:
        return (took[name, 4 * n] - took[name, n]) / (3 * n) * 1e3

    def once_s(name: str) -> float:
        return took[name, n] - per_point_ms(name) * n / 1e3

    print(
        f"cts run --yes on sim:inf: {per_point_ms('plain'):.2f} ms per point, "
        f"{once_s('plain'):.2f} s once (start-up); beside a plain busy loop "
        f"{per_point_ms('busy'):.2f} ms per point"
    )
    for what, case, base in (
        ("a receiving and a stalled viewer", "live", "plain"),
        ("a viewer looping subscribe/unsubscribe on /cts/markers and /cts/scene", "churn", "busy"),
    ):
        cost = per_point_ms(case) - per_point_ms(base)
        print(
            f"with {what}: {cost:+.2f} ms per point against without --live "
            f"(and as busy beside) (target <= 1 ms: {'met' if cost <= 1.0 else 'NOT met'}); "
            f"once per campaign {once_s(case) - once_s(base):+.2f} s (the server's start, "
            f"the close's last send and its {LINGER_S:g} s linger); {4 * n} points took "
            f"{took[case, 4 * n]:.2f} s against {took[base, 4 * n]:.2f} s"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)

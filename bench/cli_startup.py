"""CLI start-up: five `cts` commands as whole processes against a bare Typer app.

Run: python bench/cli_startup.py [REPEATS]
Target (issue "A house a newcomer can walk"): each command <= 1.5x the bare Typer app.

Every figure is the wall time of a whole process (subprocess, start to exit), repeated;
the median and the minimum are printed. The bare app is a Typer application with two
commands, written to a temporary file and run by the same Python interpreter as the
installed `cts` (read from its `#!` line), so both sides pay the same interpreter start.
This prints figures only: no asserts, the exit status says nothing about the target.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET = 1.5
REPO = Path(__file__).resolve().parent.parent

BARE_APP = '''\
import typer

app = typer.Typer(add_completion=False)


@app.command()
def hello(name: str = "world") -> None:
    """Say hello."""
    print(f"hello {name}")


@app.command()
def bye(name: str = "world") -> None:
    """Say goodbye."""
    print(f"bye {name}")


if __name__ == "__main__":
    app()
'''

COMMANDS = [
    ["--help"],
    ["ik", "--x", "20", "--y", "-10", "--alpha", "2", "--json"],
    ["fk", "--dx", "10", "--dyf", "-5", "--dym", "-5", "--json"],
    ["validate", "examples/quick-demo.yaml"],
    ["status", "--driver", "sim"],
]


def find_cts() -> tuple[str, str]:
    """The `cts` executable and where it was found: next to sys.executable, else PATH."""
    beside = Path(sys.executable).parent / "cts"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside), f"next to sys.executable ({sys.executable})"
    on_path = shutil.which("cts")
    if on_path:
        return on_path, "on PATH"
    sys.exit("cts_startup: no `cts` next to sys.executable or on PATH; pip install -e . first")


def interpreter_of(script: str) -> str:
    """The Python interpreter of a console script, from its `#!` line."""
    with open(script, "rb") as f:
        first = f.readline().decode(errors="replace").strip()
    if first.startswith("#!"):
        words = first[2:].split()
        if words and os.path.basename(words[0]) == "env" and len(words) > 1:
            found = shutil.which(words[1])
            if found:
                return found
        elif words:
            return words[0]
    return sys.executable


def time_process(argv: list[str], repeats: int) -> tuple[float, float, int]:
    """Median and minimum wall time of `argv` as a whole process, and its last exit code."""
    times = []
    code = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = subprocess.run(
            argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False
        )
        times.append(time.perf_counter() - t0)
        code = done.returncode
    return statistics.median(times), min(times), code


def main(repeats: int = 9) -> None:
    cts, where = find_cts()
    python = interpreter_of(cts)
    print(f"cts          {cts}  ({where})")
    print(f"interpreter  {python}")
    print(f"repeats      {repeats} (whole processes, wall time)")
    print()

    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "bare_typer.py"
        bare.write_text(BARE_APP)
        # One untimed run each first, so that neither side pays for cold bytecode.
        subprocess.run([python, str(bare), "--help"], capture_output=True, check=False)
        for args in COMMANDS:
            subprocess.run([cts, *args], cwd=REPO, capture_output=True, check=False)
        base_med, base_min, base_code = time_process([python, str(bare), "hello"], repeats)

        rows = [("bare typer app (2 commands)", base_med, base_min, base_code)]
        for args in COMMANDS:
            med, low, code = time_process([cts, *args], repeats)
            rows.append(("cts " + " ".join(args), med, low, code))

    print(f"{'command':<52} {'median':>8} {'min':>8} {'x bare':>7} {'exit':>4}")
    for name, med, low, code in rows:
        ratio = med / base_med
        mark = "" if name.startswith("bare") else ("  ok" if ratio <= TARGET else "  over")
        print(f"{name:<52} {med * 1e3:6.0f}ms {low * 1e3:6.0f}ms {ratio:6.2f}x {code:>4}{mark}")
    print()
    print(f"target: each cts command <= {TARGET}x the bare typer app (ratio of medians)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 9)

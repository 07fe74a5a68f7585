"""CLI start-up: five `cts` commands as whole processes against a bare Typer app.

Run: python bench/cli_startup.py [REPEATS]
Targets: `cts ik` within 1.5x of the bare Typer app (issue 25 item 13), and each of the
small commands as near it as can be (issue "A house a newcomer can walk": 1.5x).

Each figure is a whole process of the installed `cts` (subprocess, start to exit), in
pairs: every repeat runs the bare app and then each command, so that a pair sees the
same load on the machine, and the ratio printed is the median of the pairs' ratios. Both
the CPU time (user + system, what the process itself costs) and the wall time are
given. The bare app is a Typer application with two commands, written to a temporary
file and run by the same Python interpreter as the installed `cts` (read from its `#!`
line), so both sides pay the same interpreter start. This prints figures only: no
asserts, the exit status says nothing about the target.
"""

from __future__ import annotations

import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Run:
    wall_s: float
    cpu_s: float
    code: int


def run_once(argv: list[str]) -> Run:
    """One whole process: its wall time, its CPU time (user + system) and exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(
        argv, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Run(wall, cpu, done.returncode)


def main(repeats: int = 15) -> None:
    cts, where = find_cts()
    python = interpreter_of(cts)
    print(f"cts          {cts}  ({where})")
    print(f"interpreter  {python}")
    print(f"repeats      {repeats} pairs (whole processes)")
    print()

    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "bare_typer.py"
        bare.write_text(BARE_APP)
        bare_argv = [python, str(bare), "hello"]
        # One untimed run each first, so that neither side pays for cold bytecode.
        run_once(bare_argv)
        for args in COMMANDS:
            run_once([cts, *args])
        bare_runs: list[Run] = []
        runs: dict[str, list[Run]] = {" ".join(args): [] for args in COMMANDS}
        for _ in range(repeats):
            bare_runs.append(run_once(bare_argv))
            for args in COMMANDS:
                runs[" ".join(args)].append(run_once([cts, *args]))

    def med(values: list[float]) -> float:
        return statistics.median(values)

    print(f"{'command':<48} {'cpu':>7} {'wall':>7} {'x bare cpu':>10} {'x wall':>7} {'exit':>4}")
    b_cpu, b_wall = med([r.cpu_s for r in bare_runs]), med([r.wall_s for r in bare_runs])
    print(f"{'bare typer app (2 commands)':<48} {b_cpu * 1e3:5.0f}ms {b_wall * 1e3:5.0f}ms")
    for name, these in runs.items():
        cpu_ratio = med([r.cpu_s / b.cpu_s for r, b in zip(these, bare_runs, strict=True)])
        wall_ratio = med([r.wall_s / b.wall_s for r, b in zip(these, bare_runs, strict=True)])
        cpu, wall = med([r.cpu_s for r in these]), med([r.wall_s for r in these])
        mark = "  ok" if cpu_ratio <= TARGET else "  over"
        print(
            f"{'cts ' + name:<48} {cpu * 1e3:5.0f}ms {wall * 1e3:5.0f}ms {cpu_ratio:9.2f}x "
            f"{wall_ratio:6.2f}x {these[-1].code:>4}{mark}"
        )
    print()
    print(
        f"target: cts ik <= {TARGET}x the bare typer app (median of the paired CPU-time "
        "ratios; the wall-time ratio beside it)"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 15)

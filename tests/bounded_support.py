"""`cts` in a subprocess under a memory limit and a time limit, for the bounded-input tests."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MEMORY_BYTES = 1 << 30  # 1 GiB of address space


def limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def cts(*args: str, seconds: float = 20) -> subprocess.CompletedProcess[str]:
    """`python -m campaign ARGS` from the repository, within MEMORY_BYTES and `seconds`."""
    return subprocess.run(
        [sys.executable, "-m", "campaign", *args],
        capture_output=True,
        text=True,
        timeout=seconds,
        preexec_fn=limits,
        cwd=ROOT,
        check=False,
    )


def resume(log: Path, folder: Path, seconds: float = 20) -> subprocess.CompletedProcess[str]:
    """`cts run` of the quick demo under --yes resuming `log`, its new log in `folder`."""
    return cts(
        *("run", "examples/quick-demo.yaml", "--driver", "sim:inf", "--yes"),
        *("--log", str(folder / "new.mcap"), "--resume", str(log)),
        seconds=seconds,
    )

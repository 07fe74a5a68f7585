"""The plan is the program: planned move time against the rig's, and the countdown against the
wall clock, through the installed `cts` command (whole processes).

Run: python bench/route.py [--scales inf,100] [--countdown-matrix PATH]

Targets (the route issue):
- on the simulator at any time scale, the planned total move time of
  examples/store-separation.yaml is within 1 % of the rig's motion time summed
  from the log (every /cts/command leg);
- on sim:10, the time left shown at the start (the banner of `cts run`) matches the
  wall time of the motion to within 2 % (operator waits excluded: `--yes`).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from campaign.log import read_log

ROOT = Path(__file__).resolve().parent.parent
MATRIX = ROOT / "examples" / "store-separation.yaml"


def cts() -> str:
    here = Path(sys.executable).with_name("cts")
    found = str(here) if here.exists() else shutil.which("cts")
    if not found:
        sys.exit("bench/route.py: no installed `cts` next to this Python or on PATH")
    return found


def planned_total_s(matrix: Path) -> tuple[float, float]:
    out = subprocess.run(
        [cts(), "plan", str(matrix), "--format", "json"], capture_output=True, text=True, check=True
    ).stdout
    plan = json.loads(out)
    return plan["total_move_s"], plan["total_s"]


def run(matrix: Path, scale: str, log: Path) -> str:
    done = subprocess.run(
        [cts(), "run", str(matrix), "--driver", f"sim:{scale}", "--yes", "--log", str(log)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        sys.exit(f"cts run failed ({done.returncode}): {done.stderr.strip()}")
    return done.stdout + done.stderr


def seconds(text: str) -> float:
    """'1 h 02 min 05 s', '17 min 31 s' or '5.8 s' in seconds."""
    total = 0.0
    for value, unit in re.findall(r"([\d.]+) (h|min|s)\b", text):
        total += float(value) * {"h": 3600, "min": 60, "s": 1}[unit]
    return total


def motion_check(scales: list[str]) -> None:
    planned_move_s, _ = planned_total_s(MATRIX)
    print(f"{MATRIX.name}: planned move time {planned_move_s:.1f} s (every leg, park to park)")
    for scale in scales:
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "log.mcap"
            run(MATRIX, scale, log)
            commands = read_log(log).decode("/cts/command")
        rig_s = sum(c["move_s"] for c in commands)
        off = 100 * (rig_s - planned_move_s) / planned_move_s
        verdict = "met" if abs(off) <= 1 else "NOT met"
        print(
            f"  sim:{scale:>4}: rig motion {rig_s:8.1f} s over {len(commands)} legs, "
            f"{off:+.2f} % of the plan (target within 1 %: {verdict})"
        )


def countdown_check(matrix: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log.mcap"
        out = run(matrix, "10", log)
        raw = read_log(log)
    banner = next(line for line in out.splitlines() if "to go;" in line)
    shown = seconds(banner.split("about ", 1)[1].split(" (", 1)[0])
    commands = raw.messages["/cts/command"]
    first = raw.decode("/cts/command")[0]
    start_ns = commands[0][0] - first["wall_s"] * 1e9
    wall_s = (commands[-1][0] - start_ns) / 1e9
    off = 100 * (shown - wall_s) / wall_s
    verdict = "met" if abs(off) <= 2 else "NOT met"
    print(
        f"{matrix.name} on sim:10: the banner said about {shown:.1f} s to go; the motion "
        f"took {wall_s:.1f} s of wall time, first leg to last"
    )
    print(f"  shown - actual: {off:+.2f} % (target within 2 %: {verdict})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default="inf,100", help="sim time scales, comma separated")
    parser.add_argument("--countdown-matrix", type=Path, default=MATRIX)
    args = parser.parse_args()
    print(f"cts: {cts()}")
    motion_check([s.strip() for s in args.scales.split(",") if s.strip()])
    countdown_check(args.countdown_matrix)


if __name__ == "__main__":
    main()

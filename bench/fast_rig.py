"""The ttp rig with movers that take no time, for the benchmarks that time the runner alone.

`write_fast_rig(folder)` writes it beside a matrix as `fast-ttp.yaml` (a matrix names it
with `rig: fast-ttp.yaml`): the built-in rig file with every mover's speed and
acceleration limits raised a millionfold, so that a move lasts at most a sample or two
and what a benchmark times is the runner, the log and the command line.
"""

from __future__ import annotations

import re
from pathlib import Path

from schemas.rig import BUILTIN_DIR

FAST_RIG = "fast-ttp.yaml"
# Written as integers: YAML reads 1e6 as a string.
LIMITS = {"max_speed_mm_s": "1000000", "max_accel_mm_s2": "1000000000000"}


def fast_rig_text() -> str:
    """The ttp rig file's text with the fast movers (its comments kept)."""
    text = (BUILTIN_DIR / "ttp.yaml").read_text()
    for key, value in LIMITS.items():
        text, count = re.subn(rf"(\b{key}:\s*)[0-9.]+", rf"\g<1>{value}", text)
        if count != 3:  # one per mover: the file changed shape, and this must follow it
            raise SystemExit(f"fast_rig: {count} '{key}' values in ttp.yaml, expected 3")
    return text


def write_fast_rig(folder: Path) -> Path:
    """`folder/fast-ttp.yaml`, for a matrix in that folder that says `rig: fast-ttp.yaml`."""
    path = folder / FAST_RIG
    path.write_text(fast_rig_text())
    return path

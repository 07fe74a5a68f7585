"""The command line's output as a user meets it: the version, and tables that are never cut."""

import fcntl
import json
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from campaign import __version__
from campaign.cli import main


def run(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def test_version_prints_the_version_and_exits_0(capsys):
    code, out, err = run(capsys, "--version")
    assert (code, out, err) == (0, f"cts {__version__}\n", "")


def test_version_is_one_line_from_the_installed_command():
    done = subprocess.run(
        [sys.executable, "-m", "campaign", "--version"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0 and done.stdout == f"cts {__version__}\n", done.stderr


# --- output that is never cut (issue 23 item 5) ----------------------------------------

REPO = Path(__file__).resolve().parent.parent
STORE = REPO / "examples" / "store-separation.yaml"
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")

# Long run ids (a Mach and pressure list) and a refused point with a long reason.
LONG = """\
campaign: long-ids
runs:
  - id: GRID
    mach: [0.6, 0.8]
    pressure_bar: [0.9, 1.1]
    theta_deg: 0
    settle_s: 0
    repeat: 2
    points:
      - {x_mm: 0, y_mm: -10, alpha_deg: 0}
      - {x_mm: 20, y_mm: -40, alpha_deg: 1}
"""


def cts(*args, cwd=None):
    """The installed command's stdout, on a pipe."""
    done = subprocess.run(
        [sys.executable, "-m", "campaign", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )
    return done.returncode, done.stdout, done.stderr


def on_terminal(columns, *args, cwd=None):
    """The command's screen on a pseudo-terminal `columns` wide."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 60, columns, 0, 0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "campaign", *args],
        stdin=slave,
        stdout=slave,
        stderr=slave,
        cwd=cwd,
        close_fds=True,
    )
    os.close(slave)
    seen = b""
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    proc.wait(timeout=60)
    return ANSI.sub("", seen.decode()).replace("\r\n", "\n")


def rows(text):
    """The cells of every table row, stripped: [[cell, ...], ...]."""
    return [
        [c.strip() for c in line.strip().strip("│┃").split("│")]
        for line in text.splitlines()
        if line.startswith("│")
    ]


def expected_plan_rows():
    """Each point of the example's plan: its index and mover targets as the table writes them."""
    from campaign.planning import open_inputs, plan_matrix

    inputs = open_inputs(STORE, None)
    return [
        [str(p.point.index), *(f"{v:.3f}" for v in p.movers_mm)]
        for p in plan_matrix(inputs.matrix, inputs.rig).points
    ]


def point_rows(table_rows):
    return [[r[0], r[4], r[5], r[6]] for r in table_rows if r[0].isdigit()]


def test_a_piped_plan_is_never_cut(tmp_path):
    code, out, err = cts("plan", str(STORE))
    assert code == 0, err
    assert "…" not in out
    table = rows(out)
    assert point_rows(table) == expected_plan_rows()
    assert all(r[-1] in ("ok", "theta 6", "end") for r in table)  # the status column is there
    assert "Run GRID-M0.6-P0.9: Mach 0.6, 0.9 bar, theta 0 deg, 17 points\n" in out
    # A refusal's whole reason, after its table.
    matrix = tmp_path / "m.yaml"
    matrix.write_text(
        LONG.replace("x_mm: 0, y_mm: -10", "x_mm: -40, y_mm: -5").replace(
            "x_mm: 20, y_mm: -40, alpha_deg: 1", "x_mm: 120, y_mm: 10, alpha_deg: 0"
        )
    )
    code, out, _ = cts("plan", str(matrix))
    assert code == 3 and "…" not in out
    reason = r"point leg: path comes within [\d.]+ mm of parent pylon .* proposed detour through"
    assert re.search(rf"GRID-M0\.8-P1\.1 point 2 refused: {reason}", out)


def test_a_plan_at_80_columns_wraps_rather_than_cuts():
    screen = on_terminal(80, "plan", str(STORE))
    assert "…" not in screen
    assert max(len(line) for line in screen.splitlines() if line.startswith(("│", "┃"))) <= 80
    # Every value whole on its row: the headers wrap to make room, the values do not.
    table = [r for r in rows(screen) if r[0]]
    assert point_rows(table) == expected_plan_rows()


def test_a_piped_analysis_and_one_at_80_columns_are_never_cut(tmp_path, capsys):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(LONG)
    log = tmp_path / "run.mcap"
    code, _, err = run(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 0, err
    code, out, err = cts("analyze", str(log))
    assert code == 0, err
    assert "…" not in out
    worst = [r[-1] for r in rows(out) if r[0].startswith(("dx", "dyf", "x ["))]
    assert worst and all(re.fullmatch(r"GRID-M0\.[68]-P(0\.9|1\.1) #[1-4]", w) for w in worst)
    # The repeatability table names every run whole (8 groups: 4 runs, 2 points a pass).
    passes = [r for r in rows(out) if r[0] == "passes"]
    assert len(passes) == 8 and {r[1] for r in passes} == {
        f"GRID-M{m}-P{p}" for m in ("0.6", "0.8") for p in ("0.9", "1.1")
    }
    screen = on_terminal(80, "analyze", str(log))
    assert "…" not in screen and "GRID-M0." in screen
    assert max(len(line) for line in screen.splitlines() if line.startswith(("│", "┃"))) <= 80


# --- one machine-readable convention: --format json and --json everywhere -------------


@pytest.mark.parametrize(
    "args",
    [
        ["ik", "--x", "20", "--y", "-10", "--alpha", "2"],
        ["fk", "--dx", "10", "--dyf", "-5", "--dym", "-5"],
        ["status", "--driver", "sim:inf"],
        ["home", "--driver", "sim:inf"],
        ["plan", str(REPO / "examples" / "quick-demo.yaml")],
        ["validate", str(REPO / "examples" / "quick-demo.yaml")],
    ],
)
def test_json_and_format_json_give_the_same_document(capsys, args):
    docs = []
    for flag in (["--json"], ["--format", "json"]):
        code, out, err = run(capsys, *args, *flag)
        assert code == 0, err
        docs.append(json.loads(out))
    assert docs[0] == docs[1] and docs[0]


def test_analyze_takes_json_as_format_json(tmp_path, capsys):
    log = tmp_path / "demo.mcap"
    code, _, err = run(capsys, "demo", "--driver", "sim:inf", "--log", str(log))
    assert code == 0, err
    docs = []
    for flag in (["--json"], ["--format", "json"]):
        code, out, err = run(capsys, "analyze", str(log), *flag)
        assert code == 0, err
        docs.append(json.loads(out))
    assert docs[0] == docs[1] and docs[0]["counts"]["accepted"] == 4


@pytest.mark.parametrize(
    "command, usage",
    [
        ("validate", "Usage: cts validate [OPTIONS] MATRIX.yaml"),
        ("run", "Usage: cts run [OPTIONS] MATRIX.yaml"),
        ("analyze", "Usage: cts analyze [OPTIONS] LOG.mcap..."),
        ("calibrate geometry", "Usage: cts calibrate geometry [OPTIONS] LOG.mcap|CSV..."),
    ],
)
def test_usage_lines_name_the_arguments_without_braces(capsys, command, usage):
    code, out, _ = run(capsys, *command.split(), "--help")
    assert code == 0 and out.splitlines()[0] == usage and "{" not in out.splitlines()[0]


def test_the_readmes_live_line_is_what_the_runner_prints():
    # The README's session shows the live line of D01 point 1's approach leg halfway: the
    # same line from the same numbers through the runner's own function.
    import numpy as np

    from campaign.planning import open_inputs, plan_matrix
    from campaign.runner.progress import Motion, progress_line
    from cts_core.steps import step_rows_to_movers

    inputs = open_inputs(REPO / "examples" / "quick-demo.yaml", None)
    planned = plan_matrix(inputs.matrix, inputs.rig).points[0]
    leg = planned.legs[0]
    end = step_rows_to_movers(np.array(leg.end_steps, dtype=float), inputs.rig.steps_per_mm)
    target = (float(end[0]), float(end[1]), float(end[2]))
    # As the runner makes it (campaign.runner.execute): the leg, the point it serves.
    motion = Motion(leg.purpose, target, 0.0, leg.move_s, "D01 point 1", planned.movers_mm)
    line = progress_line(inputs.rig, motion, (137.82, -5.037, -5.037), leg.move_s - 27.8)
    session = (REPO / "README.md").read_text().split("```")[1]
    assert line in session.splitlines(), line

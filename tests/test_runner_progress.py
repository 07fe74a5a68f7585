"""The operator's live line: the measured pose, the target, the distance and time to go."""

from __future__ import annotations

import io

from rich.console import Console
from runner_support import ScriptedOperator, sim_session

from campaign.runner.display import ConsoleDisplay
from campaign.runner.progress import Motion, progress_line
from cts_core.kinematics import forward
from schemas.rig import load_rig


def test_the_line_shows_the_pose_of_the_potentiometers_and_what_is_left():
    rig = load_rig("ttp")
    pot, target = (10.0, -5.0, -4.0), (13.0, -1.0, -4.0)
    line = progress_line(rig, Motion("approach", target, 2.0, planned_s=8.0), pot, elapsed_s=5.0)
    now, to = forward(*pot, 2.0, rig.geometry), forward(*target, 2.0, rig.geometry)
    assert line == (
        f"  approach: x {now.x_mm:.3f} y {now.y_mm:.3f} mm alpha {now.alpha_deg:.3f} deg -> "
        f"x {to.x_mm:.3f} y {to.y_mm:.3f} mm alpha {to.alpha_deg:.3f} deg; "
        "5.00 mm to go, 3.0 s left"
    )
    late = progress_line(rig, Motion("settle", None, 2.0, planned_s=1.0), pot, elapsed_s=4.0)
    assert late.endswith("deg; 0.0 s left") and "to go" not in late


def test_every_motion_of_a_session_has_its_live_line_park_included(tmp_path):
    rig = sim_session(tmp_path)
    screen = io.StringIO()
    console = Console(file=screen, force_terminal=True, width=200)
    display = ConsoleDisplay(console, rig.inputs.rig, live=True)
    outcome = rig.run(ScriptedOperator(), display)
    display.close()
    assert outcome.accepted == 5
    shown = screen.getvalue()
    # Each leg named, with the point it serves (issue 23 item 14); park legs serve none.
    for purpose in ("approach", "point"):
        assert f"  {purpose} leg to R1 point 1: x " in shown, purpose
    assert "  settle at R1 point 1: x " in shown
    for purpose in ("park", "theta-change"):
        assert f"  {purpose}: x " in shown, purpose
    assert "mm to go" in shown and " left" in shown


def test_no_live_line_off_a_terminal(tmp_path):
    rig = sim_session(tmp_path)
    screen = io.StringIO()
    display = ConsoleDisplay(Console(file=screen, width=200), rig.inputs.rig)
    rig.run(ScriptedOperator(), display)
    assert "mm to go" not in screen.getvalue()

"""The operator's live line: the measured pose, the target, the distance and time to go."""

from __future__ import annotations

import io

import pytest
from rich.console import Console
from runner_support import QuietDisplay, ScriptedOperator, sim_session

from campaign.output import duration
from campaign.planning import Estimate
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner.display import ConsoleDisplay
from campaign.runner.progress import Motion, progress_line, time_left, time_to_go
from cts_core.kinematics import forward
from cts_core.rig import TunnelTimes
from drivers.status import TimeBase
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


SCALED = TimeBase("rig", 10.0)


def test_the_live_line_shows_the_point_not_the_backlash_overshoot_and_names_the_leg():
    """Issue 23 item 14: the motors' target is half the backlash past the point; the line
    shows the point, names the leg and the point it serves, and measures onto the point."""
    rig = load_rig("ttp")
    point, nut = (10.0, -5.0, -5.0), (10.025, -4.975, -4.975)
    pot = (10.0, -5.5, -5.5)
    motion = Motion("point", nut, 0.0, 1.0, "R1 point 2", point)
    line = progress_line(rig, motion, pot, 0.5)
    to = forward(*point, 0.0, rig.geometry)
    assert line.startswith("  point leg to R1 point 2: x ")
    assert f"-> x {to.x_mm:.3f} y {to.y_mm:.3f} mm alpha {to.alpha_deg:.3f} deg;" in line
    assert "; 0.71 mm to go" in line  # to the point itself, not to the motors' target
    approach = Motion("approach", (10.0, -5.5, -5.5), 0.0, 1.0, "R1 point 2", point)
    assert progress_line(rig, approach, pot, 0.5).startswith("  approach leg to R1 point 2: ")
    settle = Motion("settle", None, 0.0, 1.0, "R1 point 2")
    assert progress_line(rig, settle, pot, 0.5).startswith("  settle at R1 point 2: x ")


def test_one_clock_on_screen_named_when_the_rig_is_scaled():
    """Issue 23 item 13: at sim:10 the leg's time left and the point's countdown are both on
    the wall clock, and name the rig's clock (at 10x); at real speed nothing is added."""
    rig = load_rig("ttp")
    motion = Motion("approach", (13.0, -1.0, -4.0), 2.0, 55.3, "R1 point 1", (13.0, -1.0, -4.0))
    line = progress_line(rig, motion, (10.0, -5.0, -4.0), 0.0, SCALED)
    assert line.endswith("mm to go, 5.5 s left (wall clock; rig at 10x)")
    assert progress_line(rig, motion, (10.0, -5.0, -4.0), 0.0).endswith("55.3 s left")
    left = Estimate(334.0, 0.0, 0, 0, 0, 0, TunnelTimes())
    screen = io.StringIO()
    display = ConsoleDisplay(
        Console(file=screen, width=200), rig, live=False, compact=False, time_base=SCALED
    )
    planned = plan_matrix(open_inputs(write_matrix_at(), None).matrix, rig).points[0]
    display.point_started(planned, 1, 1, 5, left)
    assert "; about 33.4 s left (wall clock; rig at 10x)" in screen.getvalue()


def write_matrix_at():
    import tempfile
    from pathlib import Path

    from runner_support import write_matrix

    return write_matrix(Path(tempfile.mkdtemp()))


def test_the_banner_and_the_countdown_include_the_tunnels_times(tmp_path, capsys):
    """Issue 23 item 12 (the runner's half): with the tunnel's times in the matrix, the
    banner's time to go and every point's countdown count them, as cts plan does (one
    function: campaign.planning.estimate_time)."""
    from runner_support import MATRIX, write_matrix

    from campaign.cli import main
    from campaign.planning import estimate_time

    text = "tunnel_times: {mach_change_s: 600, pressure_change_s: 60, theta_change_s: 1200}\n"
    matrix = write_matrix(tmp_path, text + MATRIX)
    with pytest.raises(SystemExit) as info:
        main(
            ["run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(tmp_path / "l.mcap")]
        )
    assert info.value.code in (0, None)
    out = capsys.readouterr().out
    inputs = open_inputs(matrix, None)
    plan = plan_matrix(inputs.matrix, inputs.rig)
    whole = estimate_time(plan.route.legs, [p.point for p in plan.points], plan.tunnel_times)
    # R1 and R2 from rest (Mach, pressure), R2 at another sting tip.
    assert (whole.mach_changes, whole.pressure_changes, whole.theta_changes) == (2, 2, 1)
    # The in-process simulator has no tunnel: the banner names the tunnel's share apart.
    to_go = f"about {duration(whole.positioning_s)} of rig time to go (not waited for)"
    tunnel = f"a tunnel adds {duration(whole.tunnel_s)} ({whole.tunnel_parts()})"
    assert f"{to_go} ({whole.rig_parts()}); {tunnel}, which the simulator does not" in out
    assert whole.tunnel_s == 2 * 600 + 2 * 60 + 1200
    assert "2 Mach changes (20 min 00 s), 2 pressure changes (2 min 00 s)" in out
    # On a rig on the host's clock (serial, CAN) the tunnel's times are in the time to go.
    on_host = time_to_go(whole, TimeBase("host", 1.0))
    assert on_host == f"{duration(whole.total_s)} to go ({whole.parts()})"


def test_every_time_on_the_screen_is_on_the_wall_clock_and_the_tunnels_only_with_a_tunnel():
    """Issue 23 items 12 and 13, the demo's banner: at sim:20 the time to go is the rig's
    time over 20 (the banner said 3 min 06 s of a demo that took 7 s), the rig's parts are
    named as on its clock, and the tunnel's minutes are named apart; a point's move time
    is on the same clock; on the host's clock the tunnel is counted in."""
    left = Estimate(114.0, 2.0, 1, 1, 0, 0, TunnelTimes(120.0, 60.0, 900.0, 10.0))
    at_20 = time_to_go(left, TimeBase("rig", 20.0))
    assert at_20.startswith("5.8 s to go (wall clock; rig at 20x) (on the rig's clock 1 min")
    assert "a tunnel adds 3 min 00 s (1 Mach change (2 min 00 s), 1 pressure change" in at_20
    assert time_to_go(left, TimeBase("host", 1.0)).startswith("4 min 56 s to go (1 min 54 s")
    assert time_left(left, TimeBase("rig", 1.0)) == "1 min 56 s"
    assert time_left(left, TimeBase("host", 1.0)) == "4 min 56 s"


class Countdown(QuietDisplay):
    def __init__(self):
        super().__init__()
        self.left = []

    def point_started(self, planned, attempt, done, total, left):
        self.left.append((planned.point.key, left))


def test_each_points_countdown_counts_the_tunnels_times_still_to_come(tmp_path):
    from runner_support import MATRIX

    text = "tunnel_times: {mach_change_s: 600, pressure_change_s: 60, theta_change_s: 1200}\n"
    rig = sim_session(tmp_path, text=text + MATRIX)
    display = Countdown()
    rig.run(ScriptedOperator(), display)
    tunnel = {key: left.tunnel_s for key, left in display.left}
    # Each point starts once its run's conditions are set: in R1 only R2's change is still
    # to come (its conditions from rest, its sting change), in R2 nothing more.
    assert tunnel == {
        ("R1", 1): 600 + 60 + 1200,
        ("R1", 2): 600 + 60 + 1200,
        ("R1", 3): 600 + 60 + 1200,
        ("R2", 1): 0.0,
        ("R2", 2): 0.0,
    }
    moves = [left.move_s for _, left in display.left]
    assert moves == sorted(moves, reverse=True) and moves[-1] > 0

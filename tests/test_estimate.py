"""The entry's time estimate includes the tunnel: Mach, pressure and sting changes and the
acquisitions, from the rig file or the matrix (issue 23 item 12)."""

import json
from pathlib import Path

import pytest

from campaign.cli import main
from campaign.planning import estimate_time, open_inputs, plan_matrix
from cts_core.rig import TunnelTimes
from schemas.rig import load_rig

EXAMPLES = Path(__file__).parent.parent / "examples"
RIG_FILE = Path(__file__).parent.parent / "schemas" / "rigs" / "ttp.yaml"
TTP = load_rig("ttp")

MATRIX = """\
campaign: estimate
{times}runs:
  - id: A
    mach: [0.6, 0.8]
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.5
    points:
      - {{x_mm: 0, y_mm: -10, alpha_deg: 0}}
      - {{x_mm: 10, y_mm: -10, alpha_deg: 0}}
  - id: B
    mach: 0.8
    pressure_bar: 1.1
    theta_deg: 0
    points:
      - {{x_mm: 0, y_mm: -20, alpha_deg: 0}}
  - id: C
    mach: 0.8
    pressure_bar: 1.1
    theta_deg: 4
    acquire: {{command: [sh, -c, "echo {{}}"]}}
    points:
      - {{x_mm: 0, y_mm: -20, alpha_deg: 4}}
      - {{x_mm: 20, y_mm: -20, alpha_deg: 4}}
"""


def cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def write(tmp_path, times="", rig=None):
    path = tmp_path / "m.yaml"
    text = MATRIX.format(times=times)
    if rig is not None:
        text = text.replace("campaign: estimate\n", f"campaign: estimate\nrig: {rig}\n")
    path.write_text(text)
    return path


def test_the_plan_counts_every_change_of_the_tunnel_and_every_acquisition(tmp_path):
    plan = plan_matrix(open_inputs(write(tmp_path), None).matrix, TTP)
    e = plan.estimate
    # A-M0.6 (from rest: Mach and pressure), A-M0.8 (Mach), B (pressure), C (the sting
    # change, then the tunnel from rest again: Mach and pressure); C's 2 acquisitions.
    assert (e.mach_changes, e.pressure_changes, e.theta_changes, e.acquisitions) == (3, 3, 1, 2)
    times = TTP.tunnel_times
    assert times == TunnelTimes(120.0, 60.0, 900.0, 10.0)  # the ttp rig file's
    assert e.tunnel_s == 3 * 120 + 3 * 60 + 900 + 2 * 10
    assert e.move_s == pytest.approx(plan.total_move_s)
    assert e.settle_s == pytest.approx(4 * 0.5 + 3 * 1.0)
    assert e.total_s == pytest.approx(plan.total_s + e.tunnel_s)


def test_the_matrix_overrides_the_rig_files_times_field_by_field(tmp_path):
    times = "tunnel_times: {theta_change_s: 1800, acquisition_s: 2.5}\n"
    plan = plan_matrix(open_inputs(write(tmp_path, times), None).matrix, TTP)
    assert plan.tunnel_times == TunnelTimes(120.0, 60.0, 1800.0, 2.5)
    assert plan.estimate.tunnel_s == 3 * 120 + 3 * 60 + 1800 + 2 * 2.5


def test_a_rig_file_without_times_counts_nothing_and_says_so(tmp_path, capsys):
    rig = tmp_path / "rig.yaml"
    text = RIG_FILE.read_text()
    rig.write_text("\n".join(line for line in text.splitlines() if "times:" not in line))
    code, out, _ = cli(capsys, "plan", str(write(tmp_path, rig=str(rig))))
    assert code == 0
    assert "no tunnel times given: `tunnel.times` in the rig file" in out
    plan = plan_matrix(open_inputs(write(tmp_path, rig=str(rig)), None).matrix, load_rig(str(rig)))
    assert plan.estimate.tunnel_s == 0 and plan.estimate.total_s == plan.total_s


def test_validate_and_plan_show_the_estimate_with_the_tunnel(tmp_path, capsys):
    matrix = write(tmp_path)
    plan = plan_matrix(open_inputs(matrix, None).matrix, TTP)
    code, out, _ = cli(capsys, "validate", str(matrix))
    assert code == 0
    assert "3 Mach changes (6 min 00 s), 3 pressure changes (3 min 00 s)" in out
    assert "1 sting change (15 min 00 s), 2 acquisitions (20.0 s)" in out
    minutes, seconds = divmod(round(plan.estimate.total_s), 60)
    assert f"about {minutes} min {seconds:02d} s (" in out
    code, out, _ = cli(capsys, "plan", str(matrix), "--format", "json")
    estimate = json.loads(out)["estimate"]
    assert estimate["theta_changes"] == 1 and estimate["theta_changes_s"] == 900
    assert estimate["total_s"] == pytest.approx(plan.estimate.total_s)
    assert json.loads(out)["tunnel_times"]["mach_change_s"] == 120


def test_the_plan_table_shows_the_theta_change_as_its_own_row(tmp_path, capsys):
    matrix = write(tmp_path)
    plan = plan_matrix(open_inputs(matrix, None).matrix, TTP)
    change = next(leg for leg in plan.park_legs if leg.purpose == "theta-change")
    code, out, _ = cli(capsys, "plan", str(matrix))
    assert code == 0
    table_c = out[out.index("Run C:") :]
    rows = [[c.strip() for c in line.strip("│").split("│")] for line in table_c.splitlines()]
    cells = next(cells for cells in rows if cells[0] == "θ")
    assert cells[4:10] == [
        "275.000",
        "-10.000",
        "-10.000",
        "1",
        f"{change.move_s:.1f}",
        f"{change.min_clearance_mm:.1f}",
    ]
    assert cells[10] == "theta 4"
    assert "θ: to park, where the sting tip is changed to theta 4 deg (about 15 min 00 s)" in out
    firsts = [cells[0] for cells in rows if cells[0] in ("θ", "1")]
    assert firsts[:2] == ["θ", "1"]  # before the run's first point


def test_what_is_left_of_a_run_counts_no_change_of_its_own_conditions(tmp_path):
    # The runner's banner and countdown: the route left and the points left, with the
    # conditions the tunnel holds now.
    plan = plan_matrix(open_inputs(write(tmp_path), None).matrix, TTP)
    points = [p.point for p in plan.points]
    legs = plan.route.legs
    later = [leg for leg in legs if leg.seq >= plan.points[1].legs[0].seq]
    e = estimate_time(later, points[1:], plan.tunnel_times, conditions_of=points[0])
    assert (e.mach_changes, e.pressure_changes, e.theta_changes, e.acquisitions) == (2, 2, 1, 2)
    assert e.move_s == pytest.approx(sum(leg.move_s for leg in later))


def test_a_quoted_time_is_refused(tmp_path, capsys):
    code, _, err = cli(
        capsys, "validate", str(write(tmp_path, 'tunnel_times: {mach_change_s: "5"}\n'))
    )
    assert code == 2 and "tunnel_times.mach_change_s" in err

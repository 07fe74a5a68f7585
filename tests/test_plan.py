"""`cts plan`: mover targets, move times, ordering, formats and exit codes."""

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from route_reference import expected_legs, plan_legs

from campaign.cli import main
from campaign.planning.approach import Approach
from campaign.planning.inputs import open_inputs
from campaign.planning.ordering import shortest_order
from campaign.planning.plan import plan_matrix
from cts_core import inverse
from cts_core.motion import move_time_s
from schemas.expand import load_matrix
from schemas.matrix_schema import SCHEMA_PATH, run_matrix_schema
from schemas.rig import load_rig

EXAMPLES = Path(__file__).parent.parent / "examples"
RIG = load_rig("ttp")

MATRIX = """\
campaign: plan-test
runs:
  - id: A
    mach: [0.6, 0.8]
    pressure_bar: 1.0
    theta_deg: 2
    settle_s: 0.5
    repeat: 2
    points:
      - {x_mm: 10, y_mm: -5, alpha_deg: 1}
      - grid: {y_mm: [0, -10], x_mm: {start: 0, stop: 25, step: 10}, alpha_deg: 2}
  - id: B
    mach: 0.9
    pressure_bar: 1.1
    theta_deg: 0
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - {x_mm: 400, y_mm: 0, alpha_deg: 0}
      - {x_mm: 30, y_mm: -20, alpha_deg: 0}
"""


def write(tmp_path, text=MATRIX):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return path


def run_cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def test_expansion_order_ids_and_repeats(tmp_path):
    m = load_matrix(write(tmp_path))
    assert [r.id for r in m.runs] == ["A-M0.6-P1", "A-M0.8-P1", "B"]
    a = m.runs[0].points
    # One pass: the pose, then the grid with y outer (written first) and x inner.
    one_pass = [(p.x_mm, p.y_mm) for p in a[:7]]
    assert one_pass == [(10, -5), (0, 0), (10, 0), (20, 0), (0, -10), (10, -10), (20, -10)]
    assert len(a) == 14 and [p.index for p in a] == list(range(1, 15))
    assert [p.repeat for p in a] == [1] * 7 + [2] * 7
    assert [p.point for p in a[7:]] == list(range(1, 8))
    assert all(p.settle_s == 0.5 and p.theta_deg == 2 for p in a)
    assert m.runs[2].points[0].settle_s == 1.0  # the built-in default


def test_plan_json_has_every_promised_key_and_true_values(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "plan", str(write(tmp_path)), "--format", "json")
    assert code == 3  # one point is out of the X stroke
    plan = json.loads(out)
    assert {"campaign", "points", "total_move_s", "total_s", "refused"} <= plan.keys()
    assert plan["campaign"] == "plan-test" and plan["refused"] == 1
    keys = {
        "run",
        "index",
        "mach",
        "pressure_bar",
        "theta_deg",
        "x_mm",
        "y_mm",
        "alpha_deg",
        "dx_mm",
        "dyf_mm",
        "dym_mm",
        "dx_steps",
        "dyf_steps",
        "dym_steps",
        "move_s",
        "status",
        "reason",
    }
    assert all(keys <= p.keys() for p in plan["points"])
    refused = [p for p in plan["points"] if p["status"] == "refused"]
    assert len(refused) == 1 and "X mover stroke" in refused[0]["reason"]
    assert refused[0]["run"] == "B" and refused[0]["index"] == 2 and refused[0]["move_s"] == 0

    ok = [p for p in plan["points"] if p["status"] == "ok"]
    for p in ok:
        m = inverse(p["x_mm"], p["y_mm"], p["alpha_deg"], p["theta_deg"])
        assert p["dx_mm"] == pytest.approx(m.dx_mm, abs=1e-9)
        assert p["dym_steps"] == round(m.dym_mm * 200)
    # The route, rebuilt independently from its documented rules: from park through every
    # ok point (approach legs where a mover would arrive from the wrong side), through park
    # for the theta change (2 -> 0 deg), and back to park; each leg a synchronised trapezoid.
    expected = expected_legs(RIG, ok)
    legs = plan_legs(plan)
    assert [(p, k, e) for p, k, e, _ in legs] == [(p, k, e) for p, k, e, _ in expected]
    assert [t for *_, t in legs] == pytest.approx([t for *_, t in expected])
    assert {p for p, *_ in legs} == {"approach", "point", "theta-change", "park"}
    for p in ok:  # a point's move time is the sum of its legs
        mine = [t for _, k, _, t in expected if k == (p["run"], p["index"])]
        assert p["move_s"] == pytest.approx(sum(mine))
    park_s = sum(t for _, k, _, t in expected if k is None)
    assert plan["park_move_s"] == pytest.approx(park_s)
    assert plan["total_move_s"] == pytest.approx(sum(t for *_, t in expected))
    settle = sum(p["settle_s"] for p in ok)
    assert plan["total_s"] == pytest.approx(plan["total_move_s"] + settle)
    # Every move was checked for collisions: clearance and nearest parts are reported.
    assert all(p["min_clearance_mm"] >= 3.0 and " / " in p["nearest"] for p in ok)


def test_csv_has_the_same_columns(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "plan", str(write(tmp_path)), "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 3 and len(rows) == 14 * 2 + 3
    assert rows[0]["run"] == "A-M0.6-P1" and rows[0]["status"] == "ok"
    assert float(rows[0]["dx_mm"]) == pytest.approx(inverse(10.0, -5.0, 1.0, 2.0).dx_mm)


def test_table_exit_0_when_all_ok(tmp_path, capsys):
    text = MATRIX.replace("      - {x_mm: 400, y_mm: 0, alpha_deg: 0}\n", "")
    code, out, err = run_cli(capsys, "plan", str(write(tmp_path, text)))
    assert code == 0, err
    assert "Run B: Mach 0.9, 1.1 bar, theta 0 deg, 2 points" in out
    assert "30 points: 30 ok, 0 refused" in out


def test_shortest_order_saves_time_and_never_crosses_runs(tmp_path):
    text = """\
campaign: zigzag
runs:
  - id: Z
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    repeat: 2
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - {x_mm: 150, y_mm: -40, alpha_deg: 0}
      - {x_mm: 10, y_mm: 0, alpha_deg: 0}
      - {x_mm: 140, y_mm: -40, alpha_deg: 0}
      - {x_mm: 20, y_mm: 0, alpha_deg: 0}
      - {x_mm: 130, y_mm: -40, alpha_deg: 0}
  - id: Y
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 5, y_mm: 0, alpha_deg: 0}
      - {x_mm: 145, y_mm: -40, alpha_deg: 0}
"""
    inputs = open_inputs(write(tmp_path, text), None)
    written = plan_matrix(inputs.matrix, inputs.rig, "as-written")
    short = plan_matrix(inputs.matrix, inputs.rig, "shortest")
    assert short.total_move_s < 0.6 * written.total_move_s
    assert short.written_order_move_s == pytest.approx(written.total_move_s)
    # Same points, each run kept together and in run order; both passes in the same order.
    assert [p.point.run for p in short.points] == [p.point.run for p in written.points]
    order = [p.point.point for p in short.points if p.point.run == "Z"]
    assert sorted(order[:6]) == list(range(1, 7)) and order[:6] == order[6:]
    # The zigzag removed: from park (dx 275) the far points first, then the near ones.
    assert [p.point.x_mm for p in short.points[:6]] == [150, 140, 130, 20, 10, 0]


ZIGZAG_WITH_TRAJECTORY = """\
campaign: zigzag
runs:
  - id: Z
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 150, y_mm: -40, alpha_deg: 0}
      - {csv: release.csv}
      - {x_mm: 140, y_mm: -40, alpha_deg: 0}
      - grid: {x_mm: [130, 20], y_mm: [-40, 0], alpha_deg: 0}
"""


def test_shortest_order_keeps_a_trajectory_whole_and_in_its_order(tmp_path):
    # A release trajectory written far-near-far: alone, its points would be sorted by x.
    (tmp_path / "release.csv").write_text(
        "x_mm,y_mm,alpha_deg\n" + "".join(f"{x},0,0\n" for x in (0, 100, 10, 90, 20))
    )
    inputs = open_inputs(write(tmp_path, ZIGZAG_WITH_TRAJECTORY), None)
    written = plan_matrix(inputs.matrix, inputs.rig, "as-written")
    short = plan_matrix(inputs.matrix, inputs.rig, "shortest")
    assert short.total_move_s < written.total_move_s
    order = [p.point.point for p in short.points]
    start = order.index(2)
    assert order[start : start + 5] == [2, 3, 4, 5, 6]  # rows 1-5 of the CSV, together
    assert sorted(order) == list(range(1, 12))


def test_a_run_written_as_written_is_never_reordered(tmp_path):
    (tmp_path / "release.csv").write_text("x_mm,y_mm,alpha_deg\n0,0,0\n100,0,0\n")
    text = ZIGZAG_WITH_TRAJECTORY.replace("theta_deg: 0\n", "theta_deg: 0\n    order: as-written\n")
    inputs = open_inputs(write(tmp_path, text), None)
    short = plan_matrix(inputs.matrix, inputs.rig, "shortest")
    assert [p.point.point for p in short.points] == list(range(1, 9))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(-40, 250), st.integers(-80, 80)), min_size=2, max_size=14),
    st.data(),
)
def test_shortest_order_keeps_every_block_whole_and_never_costs_more(xy, data):
    targets = np.array([(x, y, y) for x, y in xy], dtype=float)
    cuts = sorted(data.draw(st.sets(st.integers(0, len(xy)), max_size=6)))
    pairs = list(zip(cuts[::2], cuts[1::2], strict=False))  # an odd cut is left over
    blocks = [(a, b) for a, b in pairs if b - a >= 2]
    v, acc = np.full(3, 5.0), np.full(3, 20.0)
    start = np.array([275.0, -10.0, -10.0])
    order = shortest_order(start, targets, v, acc, budget_s=1.0, blocks=blocks)
    assert sorted(order) == list(range(len(xy)))
    for a, b in blocks:
        at = order.index(a)
        assert order[at : at + b - a] == list(range(a, b))

    def cost(sequence):
        path = np.vstack([start, targets[sequence]])
        return float(move_time_s(np.diff(path, axis=0), v, acc).sum())

    assert cost(order) <= cost(list(range(len(xy)))) + 1e-9


def test_examples_are_valid(capsys):
    for name in ("quick-demo.yaml", "store-separation.yaml"):
        code, out, err = run_cli(capsys, "validate", str(EXAMPLES / name))
        assert code == 0, err
        assert "valid" in out


def test_published_schema_is_current():
    assert json.loads(SCHEMA_PATH.read_text()) == run_matrix_schema()


def test_schema_refuses_unknown_keys_for_editors():
    schema = run_matrix_schema()
    assert schema["additionalProperties"] is False
    pose = schema["$defs"]["PosePoint"]
    assert pose["additionalProperties"] is False
    assert set(pose["required"]) == {"x_mm", "y_mm", "alpha_deg"}


def test_rig_from_the_matrix_is_relative_to_it(tmp_path, capsys):
    rig_text = (Path(__file__).parent.parent / "schemas/rigs/ttp.yaml").read_text()
    (tmp_path / "rigs").mkdir()
    (tmp_path / "rigs/narrow.yaml").write_text(
        rig_text.replace("name: ttp", "name: narrow")
        .replace("{min: -50, max: 300}", "{min: 0, max: 20}")
        .replace("park: {dx_mm: 275,", "park: {dx_mm: 10,")
    )
    text = MATRIX.replace("campaign: plan-test\n", "campaign: plan-test\nrig: rigs/narrow.yaml\n")
    code, out, _ = run_cli(capsys, "plan", str(write(tmp_path, text)), "--format", "json")
    plan = json.loads(out)
    assert plan["rig"] == "narrow"
    assert code == 3 and plan["refused"] > 1
    # --rig overrides the matrix's own rig.
    code, out, _ = run_cli(
        capsys, "plan", str(write(tmp_path, text)), "--rig", "ttp", "--format", "json"
    )
    assert json.loads(out)["rig"] == "ttp" and json.loads(out)["refused"] == 1


def test_missing_rig_named_by_the_matrix(tmp_path, capsys):
    text = MATRIX.replace("campaign: plan-test\n", "campaign: plan-test\nrig: nowhere.yaml\n")
    code, _, err = run_cli(capsys, "plan", str(write(tmp_path, text)))
    assert code == 2
    assert "rig 'nowhere.yaml' named by this matrix" in err
    assert "no such rig file" in err


def test_move_time_of_a_single_long_x_move(tmp_path):
    text = (
        MATRIX.split("  - id: B")[0]
        .replace("mach: [0.6, 0.8]", "mach: 0.6")
        .replace("repeat: 2", "repeat: 1")
    )
    text = text.replace(
        "      - grid: {y_mm: [0, -10], x_mm: {start: 0, stop: 25, step: 10}, alpha_deg: 2}\n", ""
    )
    text = text.replace(
        "{x_mm: 10, y_mm: -5, alpha_deg: 1}", "{x_mm: 175, y_mm: -10, alpha_deg: 0}"
    ).replace("theta_deg: 2", "theta_deg: 0")
    inputs = open_inputs(write(tmp_path, text), None)
    plan = plan_matrix(inputs.matrix, inputs.rig, approach=Approach(0))
    # Straight moves (no backlash compensation): from park (dx 275) 100 mm upstream at 5 mm/s with 20 mm/s^2 ramps: 100/5 + 5/20, there and back.
    assert plan.points[0].movers_mm[0] == pytest.approx(175.0)  # dx
    assert plan.points[0].move_s == pytest.approx(20.25)
    assert plan.total_move_s == pytest.approx(40.5)
    assert plan.total_s == pytest.approx(40.5 + 0.5)
    assert math.isclose(plan.park_move_s, 20.25)


COLLISIONS = """\
campaign: collisions
runs:
  - id: C
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: -40, y_mm: -5, alpha_deg: 0}
      - {x_mm: 120, y_mm: 10, alpha_deg: 0}
      - {x_mm: 100, y_mm: -98, alpha_deg: -16}
      - {x_mm: 60, y_mm: -40, alpha_deg: 0}
"""


def test_plan_refuses_a_path_that_cuts_the_pylon_and_a_pose_in_the_floor(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "plan", str(write(tmp_path, COLLISIONS)), "--format", "json")
    assert code == 3
    points = json.loads(out)["points"]
    assert [p["status"] for p in points] == ["ok", "refused", "refused", "ok"]
    # Both ends of the second move are clear of everything; the straight path between is not.
    cut = points[1]
    assert cut["reason"].startswith("point leg: path comes within 1.6")
    assert "parent pylon" in cut["reason"] and "proposed detour through" in cut["reason"]
    # Nose-down alpha turns the nose into the floor, P_M itself being 32 mm above it.
    floor = points[2]
    assert floor["reason"].startswith("point leg: end point: store nose collides with lower wall")
    assert floor["min_clearance_mm"] < 0
    # The last point is reached from the first, the last point kept.
    assert points[3]["min_clearance_mm"] > 3.0
    assert points[3]["move_s"] > 0 and points[1]["move_s"] == points[2]["move_s"] == 0


def test_validate_reports_collisions_at_their_lines(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["validate", str(write(tmp_path, COLLISIONS))])
    err = capsys.readouterr().err.splitlines()
    assert info.value.code == 3  # collisions only: a safety refusal
    assert [line.split(":")[2] for line in err] == ["9", "10"]
    assert "parent pylon" in err[0] and "lower wall" in err[1]


def test_envelope_draws_one_png_per_theta(tmp_path, capsys):
    out = tmp_path / "pics" / "env.png"
    code, stdout, _ = run_cli(
        capsys, "envelope", str(EXAMPLES / "store-separation.yaml"), "--png", str(out)
    )
    assert code == 0
    written = stdout.split()
    assert written == [str(out), str(out.with_name("env-theta6.png"))]
    for path in written:
        data = Path(path).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 20_000


def test_envelope_of_a_plan_with_refusals_exits_3(tmp_path, capsys):
    code, _, err = run_cli(
        capsys, "envelope", str(write(tmp_path, COLLISIONS)), "--png", str(tmp_path / "c.png")
    )
    assert code == 3 and (tmp_path / "c.png").exists()
    assert "2 of 4 points refused" in err

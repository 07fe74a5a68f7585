"""The `trajectory:` of a run: validated with FILE:LINE:COLUMN, expanded, planned, shown."""

import json
import math
import shutil
import textwrap
from pathlib import Path

import pytest

from campaign.cli import main
from schemas.expand import load_matrix

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def example(tmp_path, edit=lambda text: text, prediction=None):
    """The example trajectory matrix in tmp_path (with its DAQ), edited."""
    shutil.copy(EXAMPLES / "sim_daq.py", tmp_path / "sim_daq.py")
    text = (EXAMPLES / "trajectory.yaml").read_text()
    (tmp_path / "trajectory-prediction.csv").write_text(
        prediction or (EXAMPLES / "trajectory-prediction.csv").read_text()
    )
    path = tmp_path / "t.yaml"
    path.write_text(edit(text))
    return path


def cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def problems(capsys, path):
    code, _, err = cli(capsys, "validate", str(path))
    lines = err.splitlines()
    assert all("Traceback" not in line for line in lines)
    found = []
    for line in lines:
        assert line.startswith(f"cts: {path}:") or line.startswith("cts: "), line
        found.append(line.removeprefix("cts: "))
    return code, found


def line_of(path, needle):
    for n, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if needle in line:
            return n
    raise AssertionError(needle)


def test_the_example_is_valid_and_plans_its_carriage_pose(tmp_path, capsys):
    path = example(tmp_path)
    code, out, err = cli(capsys, "validate", str(path))
    assert code == 0, err
    assert "1 point, 1 trajectory (up to 240 rig poses)" in out
    code, out, err = cli(capsys, "validate", str(path), "--json")
    assert code == 0, err
    checked = json.loads(out)
    assert (checked["trajectories"], checked["trajectory_rig_poses"]) == (1, 240)
    code, out, err = cli(capsys, "plan", str(path), "--format", "json")
    assert code == 0, err
    plan = json.loads(out)
    (t,) = plan["trajectories"]
    assert (t["run"], t["index"], t["method"], t["order"]) == ("T01", 1, "rk4", 4)
    assert (t["steps"], t["evaluations"]) == (60, 240)
    # The estimate counts a settle and an acquisition for each rig pose it may take.
    assert plan["estimate"]["acquisitions"] == 240
    assert plan["estimate"]["settle_s"] == pytest.approx(240 * 0.2)
    assert t["source"] == f"{path}:{line_of(path, 'trajectory:')}:5"
    assert t["flight"]["mach"] == 0.8
    assert t["flight"]["speed_m_s"] == pytest.approx(267.59, abs=0.01)  # ISA at 1500 m
    # The carriage pose is the run's one point, reached along checked legs.
    (point,) = plan["points"]
    assert (point["x_mm"], point["y_mm"], point["alpha_deg"], point["status"]) == (0, 0, 0, "ok")
    assert [leg["purpose"] for leg in point["legs"]] == ["approach", "point"]
    code, out, _ = cli(capsys, "plan", str(path))
    assert "rk4 in steps of 0.01 s full scale, at most 60 steps and 240 rig poses" in out
    from campaign.planning import open_inputs, plan_matrix, plan_tables

    inputs = open_inputs(path, None)
    (run,) = plan_tables(plan_matrix(inputs.matrix, inputs.rig))
    assert list(run.table.columns[-1].cells) == ["ok", "end"]  # the point, then park
    assert "T01 point 1: the trajectory starts here (its carriage pose)" in run.notes
    assert "T01 point 1: the trajectory starts here" in out


def test_the_expansion_gives_cts_core_values_at_each_mach(tmp_path):
    path = example(tmp_path, lambda t: t.replace("mach: 0.8", "mach: [0.7, 0.9]"))
    matrix = load_matrix(path)
    assert [r.id for r in matrix.runs] == ["T01-M0.7-P1", "T01-M0.9-P1"]
    flights = [r.trajectory.model.flight for r in matrix.runs]
    assert [f.mach for f in flights] == [0.7, 0.9]
    assert flights[1].speed_m_s / flights[0].speed_m_s == pytest.approx(0.9 / 0.7)
    t = matrix.runs[0].trajectory
    assert matrix.runs[0].points[0].trajectory is t
    assert t.model.store.cg_forward_m == -0.05 and t.model.scale == 0.05
    assert t.model.ejector.load(0.0, 0.05) == (35000.0, -1750.0)
    assert t.model.damping.cmq_per_rad == -300
    assert t.balance.moment.value == "pitching_moment_Nm" and t.balance.moment.sign == 1.0
    assert t.ends.margin_mm == 1 and t.ends.pitch_limit_deg == 30
    assert len(t.prediction) == 61 and t.prediction[1].line == 3
    # The prediction is one of the files the log attaches and hashes.
    assert (tmp_path / "trajectory-prediction.csv").resolve() in {
        p.resolve() for p in matrix.csv_files
    }


def test_the_tunnel_pressure_is_static_or_total(tmp_path):
    static = load_matrix(example(tmp_path)).runs[0].trajectory
    assert static.tunnel_q_pa(0.8, 1.0) == pytest.approx(0.7 * 1e5 * 0.64)
    total = (
        load_matrix(
            example(
                tmp_path,
                lambda t: t.replace("scale: 0.05", "scale: 0.05\n      tunnel_pressure: total"),
            )
        )
        .runs[0]
        .trajectory
    )
    assert total.tunnel_q_pa(0.8, 1.0) == pytest.approx(0.7 * 1e5 * 0.64 * (1 + 0.2 * 0.64) ** -3.5)


def test_a_flight_by_dynamic_pressure_and_speed_and_the_parents_attitude(tmp_path):
    path = example(
        tmp_path,
        lambda t: t.replace(
            "altitude_m: 1500                         # standard atmosphere; at the run's Mach",
            "dynamic_pressure_pa: 30000\n        speed_m_s: 250\n        parent_alpha_deg: 2",
        ).replace("parent_pitch_deg: 0 ", "parent_pitch_deg: 5 "),
    )
    f = load_matrix(path).runs[0].trajectory.model.flight
    assert (f.dynamic_pressure_pa, f.speed_m_s, f.flight_path_deg) == (30000, 250, 3.0)
    assert f.gravity_xz_m_s2 == pytest.approx(
        (9.80665 * math.sin(math.radians(3)), -9.80665 * math.cos(math.radians(3)))
    )


@pytest.mark.parametrize(
    ("edit", "needle", "message"),
    [
        (
            lambda t: t.replace("mass_kg: 900", "mas_kg: 900"),
            "mas_kg",
            "unknown key 'mas_kg'; did you mean 'mass_kg'?",
        ),
        (
            lambda t: t.replace("unit: N*m", "unit: Nm"),
            "unit: Nm",
            "unknown moment unit 'Nm' (known: N*m, N*mm, kN*m, lbf*in, lbf*ft)",
        ),
        (
            lambda t: t.replace("positive: aft", "positive: back"),
            "positive: back",
            "positive: Input should be 'aft' or 'forward'",
        ),
        (
            lambda t: t.replace("method: rk4", "method: rk5"),
            "method: rk5",
            "unknown integration method 'rk5'",
        ),
        (
            lambda t: t.replace("altitude_m: 1500 ", "altitude_m: 1500\n        speed_m_s: 250 "),
            "altitude_m: 1500",
            "give altitude_m, or dynamic_pressure_pa and speed_m_s, not both",
        ),
        (lambda t: t.replace("dt_s: 0.01", "dt_s: -0.01"), "dt_s", "greater than 0"),
        (lambda t: t.replace("scale: 0.05", "scale: 20"), "scale:", "less than or equal to 1"),
        (
            lambda t: t.replace(
                "    trajectory:", "    points: [{x_mm: 0, y_mm: 0, alpha_deg: 0}]\n    trajectory:"
            ),
            "- id: T01",
            "give the run's points, or its trajectory",
        ),
    ],
)
def test_a_bad_trajectory_is_refused_where_it_is_written(tmp_path, capsys, edit, needle, message):
    path = example(tmp_path, edit)
    code, found = problems(capsys, path)
    assert code == 2
    assert any(message in f and f.startswith(f"{path}:{line_of(path, needle)}:") for f in found), (
        found
    )


@pytest.mark.parametrize(
    ("edit", "needle", "message"),
    [
        (
            lambda t: t.replace(
                "- {stroke_m: 0.1, force_N: 30000", "- {stroke_m: 0.0, force_N: 30000"
            ),
            "stroke_m: 0.0, force_N: 30000",
            "stroke_m 0 does not follow 0: it must increase",
        ),
        (
            lambda t: t.replace("- {stroke_m: 0.0, force_N: 40000", "- {t_s: 0.0, force_N: 40000"),
            "t_s: 0.0",
            "the ejector is against stroke: give stroke_m",
        ),
        (
            lambda t: t.replace(
                "- {stroke_m: 0.0, force_N: 40000", "- {stroke_m: 0.02, force_N: 40000"
            ),
            "stroke_m: 0.02",
            "the table starts at stroke_m 0, not 0.02",
        ),
        (
            lambda t: t.replace("    theta_deg: 0", "    theta_deg: 0\n    repeat: 2"),
            "repeat: 2",
            "a trajectory is flown once",
        ),
        (
            lambda t: t.replace("dt_s: 0.01,", "dt_s: 0.000001,"),
            "dt_s",
            "2,400,000 rig poses (rk4, 0.6 s in steps of 1e-06 s), more than the limit of 100,000",
        ),
        (
            lambda t: t[: t.index("    acquire:\n")] + t[t.index("    trajectory:\n") :],
            "trajectory:",
            "a trajectory needs an acquire step",
        ),
        (
            lambda t: t.replace(
                "      timeout_s: 10\n      limits:", "      when: accepted-only\n      limits:"
            ),
            "      command: [python3, sim_daq.py]",  # the acquire step's mapping
            "the acquire step of a trajectory runs at every step: when: accepted-only cannot be",
        ),
        (
            lambda t: t.replace(
                "y_mm: 0, alpha_deg: 0}    # the carriage",
                "y_mm: -125, alpha_deg: 0}    # the carriage",
            ),
            "start:",
            "refused: dyf_mm=-125.000 outside the fixed Y mover stroke",
        ),
    ],
)
def test_what_only_the_expansion_sees_is_refused_where_it_is_written(
    tmp_path, capsys, edit, needle, message
):
    path = example(tmp_path, edit)
    code, found = problems(capsys, path)
    assert code == 2
    assert any(message in f and f.startswith(f"{path}:{line_of(path, needle)}:") for f in found), (
        found
    )


def test_a_bad_prediction_csv_is_refused_at_its_own_line(tmp_path, capsys):
    path = example(tmp_path, prediction="t_s,x_m,z_m,theta\n0,0,0,0\n")
    code, found = problems(capsys, path)
    assert code == 2
    shown = tmp_path / "trajectory-prediction.csv"
    assert any(
        f.startswith(f"{shown}:1:13: unknown column 'theta'; did you mean 'theta_deg'?")
        for f in found
    ), found
    path = example(
        tmp_path, prediction="t_s,x_m,z_m,theta_deg\n0,0,0,0\n0.1,1,1,1\n0.1,1,1,1\n0.2,1,1,x\n"
    )
    code, found = problems(capsys, path)
    assert f"{shown}:5:9: theta_deg: expected a number, got 'x'" in found
    assert f"{shown}:4:1: t_s 0.1 does not follow 0.1: times must increase" in found
    (tmp_path / "trajectory-prediction.csv").unlink()
    code, found = problems(capsys, path)
    assert any("CSV file not found (referenced at" in f for f in found), found


def test_the_published_schema_describes_the_trajectory():
    from schemas.matrix_schema import run_matrix_schema

    defs = run_matrix_schema()["$defs"]
    assert defs["TrajectorySpec"]["additionalProperties"] is False
    assert set(defs["TrajectorySpec"]["required"]) == {
        "start",
        "scale",
        "store",
        "flight",
        "balance",
        "integration",
        "end",
    }
    assert defs["IntegrationSpec"]["properties"]["method"]["enum"] == [
        "euler",
        "heun",
        "rk4",
        "ab2",
    ]
    text = textwrap.dedent(json.dumps(defs["MomentChannel"]))
    assert "lbf*in" in text

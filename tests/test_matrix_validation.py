"""`cts validate`: every bad input found, each as FILE:LINE:COLUMN with the field named."""

import textwrap

import pytest

from campaign.cli import main

GOOD = """\
campaign: demo-1
rig: ttp
defaults:
  settle_s: 1.0
  tolerance: {position_mm: 0.05, alpha_deg: 0.01}
runs:
  - id: R01
    mach: 0.8
    pressure_bar: [0.9, 1.1]
    theta_deg: 0
    repeat: 1
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - grid: {x_mm: {start: 0, stop: 40, step: 10}, y_mm: [0, -10], alpha_deg: 0}
      - csv: traj.csv
"""
CSV = "x_mm,y_mm,alpha_deg\n0,0,0\n5,-5,0.5\n"


def validate(tmp_path, capsys, text, csv=CSV, name="m.yaml"):
    (tmp_path / "traj.csv").write_text(csv)
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    with pytest.raises(SystemExit) as info:
        main(["validate", str(path)])
    out, err = capsys.readouterr()
    return info.value.code, out, err.splitlines(), str(path)


def only_problem(tmp_path, capsys, text, csv=CSV):
    code, _, lines, path = validate(tmp_path, capsys, text, csv)
    assert code == 2, lines
    assert lines, "no message"
    assert all("Traceback" not in line for line in lines)
    return lines, path


def test_good_matrix_is_valid(tmp_path, capsys):
    code, out, err, _ = validate(tmp_path, capsys, GOOD)
    assert code in (0, None), err
    # 2 runs (two pressures) x (1 + 5*2 + 2) points
    assert "2 runs, 26 points" in out


def where(lines, path):
    """(line, column, message) of each 'cts: FILE:L:C: message' line."""
    found = []
    for line in lines:
        assert line.startswith(f"cts: {path}:"), line
        _, rest = line.split(f"{path}:", 1)
        ln, col, message = rest.split(":", 2)
        found.append((int(ln), int(col), message.strip()))
    return found


@pytest.mark.parametrize(
    ("old", "new", "line", "text"),
    [
        (
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 0}",
            "      - {x_mm: 0, y_mm: 0, alpah_deg: 0}",
            13,
            "runs[0].points[0].alpah_deg: unknown key 'alpah_deg'; did you mean 'alpha_deg'?",
        ),
        (
            "    mach: 0.8",
            "    mach: fast",
            8,
            "runs[0].mach: expected a number or a non-empty list",
        ),
        ("step: 10}", "step: ten}", 14, "runs[0].points[1].grid.x_mm.step: expected a number"),
        ("    mach: 0.8", "    mach: .nan", 8, "must be a finite number"),
        ("    mach: 0.8", "    mach: .inf", 8, "must be a finite number"),
        ("    mach: 0.8", "    mach: '0.8'", 8, "expected a number"),
        ("    mach: 0.8", "    mach: 1.5", 8, "mach 1.5 is outside rig 'ttp' range [0.2, 1.3]"),
        (
            "    pressure_bar: [0.9, 1.1]",
            "    pressure_bar: [0.9, 1.3]",
            9,
            "pressure_bar 1.3 is outside rig 'ttp' range [0.5, 1.2] bar",
        ),
        ("    theta_deg: 0", "    theta_deg: 20", 10, "theta_deg 20 is outside"),
        ("    theta_deg: 0\n", "", 7, "runs[0].theta_deg: required field is missing"),
        (
            "    repeat: 1",
            "    repeat: 0",
            11,
            "runs[0].repeat: Input should be greater than or equal to 1",
        ),
        ("    repeat: 1", "    repeat: 1.5", 11, "runs[0].repeat"),
        ("step: 10}", "step: 0}", 14, "step must not be zero"),
        ("step: 10}", "step: -10}", 14, "wrong sign"),
        (
            "  settle_s: 1.0",
            "  settle_s: -1",
            4,
            "defaults.settle_s: Input should be greater than or equal to 0",
        ),
        ("campaign: demo-1", "campaign: demo 1", 1, "campaign: String should match pattern"),
        ("      - csv: traj.csv", "      - csv: missing.csv", 0, "CSV file not found"),
        ("      - csv: traj.csv", "      - 42", 15, "expected a point {x_mm, y_mm, alpha_deg}"),
        ("    points:\n", "    pointz:\n", 12, "unknown key 'pointz'"),
        (
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 0}",
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 0, x_mm: 1}",
            13,
            "duplicate key 'runs[0].points[0].x_mm' (first given at line 13)",
        ),
        (
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 0}",
            "      - {x_mm: 400, y_mm: 0, alpha_deg: 0}",
            13,
            # One pose refused alike in both expanded runs: one problem naming both.
            "runs R01-M0.8-P0.9, R01-M0.8-P1.1 point 1 (x_mm=400, y_mm=0, alpha_deg=0) "
            "refused: dx_mm=400.000 outside the X mover stroke",
        ),
        (
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 0}",
            "      - {x_mm: 0, y_mm: 0, alpha_deg: 95}",
            13,
            "out of the support's reach",
        ),
        ("    mach: 0.8", "    mach: [0.8, 0.9", 9, "expected ',' or ']'"),
        ("    mach: 0.8", "    mach: !!python/object/apply:os.system [ls]", 8, "tag"),
    ],
)
def test_each_problem_is_reported_at_its_line(tmp_path, capsys, old, new, line, text):
    assert old in GOOD
    lines, path = only_problem(tmp_path, capsys, GOOD.replace(old, new, 1))
    joined = "\n".join(lines)
    assert text in joined
    if line:
        assert any(ln == line and text in msg for ln, _, msg in where(lines, path)), joined


def test_every_problem_is_listed_not_just_the_first(tmp_path, capsys):
    text = GOOD.replace("alpha_deg: 0}", "alpah_deg: 0}", 1).replace("    mach: 0.8", "    mach: x")
    text = text.replace("  settle_s: 1.0", "  settle_s: -2")
    lines, path = only_problem(tmp_path, capsys, text)
    got = where(lines, path)
    assert [ln for ln, _, _ in got] == [4, 8, 13, 13]  # unknown alpah_deg, missing alpha_deg


def test_duplicate_run_ids(tmp_path, capsys):
    run = GOOD[GOOD.index("  - id: R01") :]
    lines, path = only_problem(tmp_path, capsys, GOOD + run)
    assert where(lines, path) == [(16, 9, "runs[1].id: duplicate run id 'R01' (first at line 7)")]


def test_absurd_expansion_is_refused_with_the_count_without_hanging(tmp_path, capsys):
    # 40 / 1e-7 + 1 x values, 2 y values, plus 3 other points, for each of 2 runs.
    text = GOOD.replace("step: 10}", "step: 0.0000001}")
    lines, path = only_problem(tmp_path, capsys, text)
    ((ln, _, message),) = where(lines, path)
    assert ln == 7
    assert "would expand to 1,600,000,010 points, more than the limit of 100,000" in message


@pytest.mark.parametrize(
    ("csv", "line", "text"),
    [
        (
            "x_mm,y_mm,alpah_deg\n0,0,0\n",
            1,
            "unknown column 'alpah_deg'; did you mean 'alpha_deg'?",
        ),
        ("x_mm,y_mm\n0,0\n", 1, "missing column 'alpha_deg'"),
        ("x_mm,y_mm,alpha_deg\n0,0,0\n1,zero,0\n", 3, "y_mm: expected a number, got 'zero'"),
        ("x_mm,y_mm,alpha_deg\n0,0,nan\n", 2, "alpha_deg: must be a finite number"),
        ("x_mm,y_mm,alpha_deg\n0,0\n", 2, "expected 3 fields, found 2"),
        ("", 0, "CSV file is empty"),
        ("x_mm,y_mm,alpha_deg\n", 0, "header but no poses"),
        ("x_mm,y_mm,alpha_deg\n0,0,0\n450,0,0\n", 3, "refused: "),
    ],
)
def test_csv_problems_point_into_the_csv(tmp_path, capsys, csv, line, text):
    code, _, lines, _ = validate(tmp_path, capsys, GOOD, csv=csv)
    assert code == 2
    csv_path = str(tmp_path / "traj.csv")
    joined = "\n".join(lines)
    assert text in joined
    prefix = f"cts: {csv_path}:{line}:" if line else f"cts: {csv_path}: "
    assert any(x.startswith(prefix) and text in x for x in lines), joined


def test_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["validate", str(tmp_path / "nope.yaml")])
    assert info.value.code == 2
    assert "nope.yaml: no such file" in capsys.readouterr().err


# --- every independent problem at once, grouped, in the file's words (issue 23) ------

BAD2 = """\
campaign: bad2
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 40
    points:
      - {x_mm: 0, y_mm: -10, alpha_deg: 0}
  - id: R2
    mach: [0.6, 0.8, 0.9]
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - grid: {x_mm: {start: 0, stop: 20, step: -10}, y_mm: -10, alpha_deg: 0}
      - {x_mm: 0, y_mm: -130, alpha_deg: 0}
      - {x_mm: 10, y_mm: -10, alpha_deg: 0}
"""


def test_validation_reports_every_kind_of_problem_at_once(tmp_path, capsys):
    # A step sign (the format), a theta out of the rig's range (another run) and an
    # unreachable y (a third point): three independent problems, one listing.
    code, _, lines, path = validate(tmp_path, capsys, BAD2)
    assert code == 2
    assert where(lines, path) == [
        (14, 22, "runs[1].points[0].grid.x_mm: step -10 has the wrong sign to go from 0 to 20"),
        (6, 16, "run R1: theta_deg 40 is outside rig 'ttp' range [-15, 15] deg"),
        (
            15,
            9,
            "runs R2-M0.6-P1, R2-M0.8-P1, R2-M0.9-P1 (x_mm=0, y_mm=-130, alpha_deg=0) "
            "refused: dyf_mm=-130.000 outside the fixed Y mover stroke [-100, 100] mm",
        ),
    ]
    # `cts plan` and `cts run` list the same, and stop (exit 2).
    for command in ("plan", "run"):
        with pytest.raises(SystemExit) as info:
            main([command, path, "--driver", "sim:inf"] if command == "run" else [command, path])
        err = capsys.readouterr().err.splitlines()
        assert info.value.code == 2 and len(err) == 3 and "theta_deg 40" in err[1]


def test_one_unreachable_pose_in_every_expanded_run_is_one_problem(tmp_path, capsys):
    text = BAD2.replace("theta_deg: 40", "theta_deg: 4").replace("step: -10", "step: 10")
    text = text.replace("    theta_deg: 0\n", "    theta_deg: 0\n    repeat: 2\n")
    code, _, lines, _ = validate(tmp_path, capsys, text)
    assert code == 2 and len(lines) == 1
    assert "runs R2-M0.6-P1, R2-M0.8-P1, R2-M0.9-P1 points 4 and 9 (x_mm=0, y_mm=-130" in lines[0]


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "mach: 0.8",
            'mach: "0.95"',
            "runs[0].mach: expected a number or a non-empty list of "
            "numbers, got text '0.95' (write numbers without quotes)",
        ),
        (
            "pressure_bar: [0.9, 1.1]",
            'pressure_bar: [0.9, "1.1"]',
            "runs[0].pressure_bar[1]: "
            "expected a number, got text '1.1' (write numbers without quotes)",
        ),
        (
            "  settle_s: 1.0",
            '  settle_s: "1"',
            "defaults.settle_s: expected a number, got text '1' (write numbers without quotes)",
        ),
        ("repeat: 1", 'repeat: "2"', "runs[0].repeat: expected a whole number, got text '2'"),
        (
            "alpha_deg: 0}\n      - csv",
            'alpha_deg: "zero"}\n      - csv',
            "grid.alpha_deg: "
            "expected a number, a non-empty list of numbers, or {start, stop, step}, got text "
            "'zero'\n",
        ),
    ],
)
def test_a_quoted_number_is_said_to_be_text_once(tmp_path, capsys, old, new, message):
    assert old in GOOD
    code, _, lines, _ = validate(tmp_path, capsys, GOOD.replace(old, new, 1))
    assert code == 2
    # One line for one problem: the number field's two union members are one problem.
    assert len(lines) == 1 and (message.rstrip("\n") in lines[0]), lines
    if message.endswith("\n"):
        assert lines[0].endswith(message.rstrip("\n"))


def test_validate_has_machine_output_in_both_spellings(tmp_path, capsys):
    import json

    path = tmp_path / "bad2.yaml"
    path.write_text(BAD2)
    outs = []
    for flag in (["--json"], ["--format", "json"]):
        with pytest.raises(SystemExit) as info:
            main(["validate", str(path), *flag])
        out, _ = capsys.readouterr()
        assert info.value.code == 2
        outs.append(json.loads(out))
    assert outs[0] == outs[1]
    assert outs[0]["verdict"] == "invalid" and len(outs[0]["problems"]) == 3
    assert outs[0]["problems"][1] == {
        "file": str(path),
        "line": 6,
        "column": 16,
        "message": "run R1: theta_deg 40 is outside rig 'ttp' range [-15, 15] deg",
    }

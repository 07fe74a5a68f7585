"""`cts ik` and `cts fk` as a user runs them: JSON keys, tables, exit codes, stderr."""

import json
import subprocess
import sys

import pytest

from campaign.cli import main
from cts_core import forward, inverse


def run(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code, out, err


def test_ik_json_has_the_promised_keys_and_values(capsys):
    code, out, err = run(
        capsys, "ik", "--x", "20", "--y", "-10", "--alpha", "2", "--theta", "1", "--json"
    )
    assert code in (0, None) and err == ""
    data = json.loads(out)
    m = inverse(20.0, -10.0, 2.0, 1.0)
    assert data["dx_mm"] == pytest.approx(m.dx_mm, abs=1e-12)
    assert data["dyf_mm"] == pytest.approx(m.dyf_mm, abs=1e-12)
    assert data["dym_mm"] == pytest.approx(m.dym_mm, abs=1e-12)
    assert data["beta_deg"] == pytest.approx(-1.0)
    assert data["dx_steps"] == round(m.dx_mm * 200)
    assert data["dyf_steps"] == round(m.dyf_mm * 200)
    assert data["dym_steps"] == round(m.dym_mm * 200)
    achieved = forward(
        data["dx_steps"] / 200, data["dyf_steps"] / 200, data["dym_steps"] / 200, 1.0
    )
    assert data["achieved"]["y_mm"] == pytest.approx(achieved.y_mm, abs=1e-12)
    assert data["rounding_error"]["x_mm"] == pytest.approx(achieved.x_mm - 20.0, abs=1e-12)


def test_fk_json_round_trips_ik(capsys):
    _, out, _ = run(capsys, "ik", "--x", "35.5", "--y", "12", "--alpha", "-3", "--json")
    ik = json.loads(out)
    code, out, _ = run(
        capsys,
        "fk",
        "--dx",
        repr(ik["dx_mm"]),
        "--dyf",
        repr(ik["dyf_mm"]),
        "--dym",
        repr(ik["dym_mm"]),
        "--json",
    )
    fk = json.loads(out)
    assert code in (0, None)
    assert fk["x_mm"] == pytest.approx(35.5, abs=1e-9)
    assert fk["y_mm"] == pytest.approx(12.0, abs=1e-9)
    assert fk["alpha_deg"] == pytest.approx(-3.0, abs=1e-9)
    assert fk["beta_deg"] == pytest.approx(3.0, abs=1e-9)


def test_table_is_readable(capsys):
    code, out, _ = run(capsys, "ik", "--x", "0", "--y", "0", "--alpha", "0")
    assert code in (0, None)
    assert "dyf (fixed Y mover)" in out and "0.0000" in out


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["ik", "--x", "400", "--y", "0", "--alpha", "0"], "X mover stroke"),
        (["ik", "--x", "nan", "--y", "0", "--alpha", "0"], "x_mm=nan is not a finite number"),
        (["ik", "--x", "10", "--y", "0", "--alpha", "0", "--theta", "40"], "sting tip range"),
        (["ik", "--x", "10", "--y", "0", "--alpha", "120"], "support's reach"),
        (["fk", "--dx", "0", "--dyf", "-150", "--dym", "150"], "support length"),
        (["fk", "--dx", "0", "--dyf", "-60", "--dym", "60"], "rail"),
        (["ik", "--x", "1", "--y", "0", "--alpha", "0", "--rig", "nope"], "no such rig file"),
    ],
)
def test_refusals_exit_2_with_one_line(capsys, args, text):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert text in err
    assert "Traceback" not in err


def test_console_script_end_to_end():
    ok = subprocess.run(
        [sys.executable, "-m", "campaign", "ik", "--x", "5", "--y", "5", "--alpha", "1", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["dx_mm"] == pytest.approx(inverse(5.0, 5.0, 1.0, 0.0).dx_mm)
    bad = subprocess.run(
        [sys.executable, "-m", "campaign", "ik", "--x", "abc", "--y", "0", "--alpha", "0"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr and "--x" in bad.stderr

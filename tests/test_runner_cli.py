"""`cts run` and `cts demo` as a user runs them: exit codes, logs, resume."""

import getpass
import hashlib
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from runner_support import MATRIX, POINTS, write_matrix

from campaign.cli import main
from campaign.log.reader import read_log

REPO = Path(__file__).parent.parent


def run_cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def test_run_under_yes_logs_a_complete_campaign(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    code, out, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 0, err
    closing = f"{POINTS} accepted (0 out of tolerance), 0 skipped, 0 repeated, 0 retried"
    assert f"{closing}; log: {log}" in out
    # Scripted: one compact line per point, no tables.
    lines = [line for line in out.splitlines() if line.startswith("[")]
    assert [line.split(":")[0] for line in lines] == [
        "[1/5] R1 point 1, attempt 1",
        "[2/5] R1 point 2, attempt 1",
        "[3/5] R1 point 3, attempt 1",
        "[4/5] R2 point 1, attempt 1",
        "[5/5] R2 point 2, attempt 1",
    ]
    assert all("in tolerance; error 0.0" in line and " mm, " in line for line in lines)
    assert "┏" not in out and "commanded" not in out
    raw = read_log(log)
    assert raw.complete
    assert raw.ending == f"completed ({POINTS} accepted, 0 skipped, 0 not done)"
    meta = raw.metadata["cts"]
    # No --operator: the login name, and the decisions say they were automatic.
    assert meta["campaign"] == "runner-test" and meta["operator"] == getpass.getuser()
    assert meta["operator_mode"] == "auto"
    assert meta["matrix_sha256"] == hashlib.sha256(matrix.read_bytes()).hexdigest()
    rig_text = (REPO / "schemas/rigs/ttp.yaml").read_bytes()
    assert meta["rig_sha256"] == hashlib.sha256(rig_text).hexdigest()
    assert raw.attachments["matrix/matrix.yaml"] == matrix.read_bytes()
    assert raw.attachments["rig/ttp.yaml"] == rig_text
    assert [d["decision"] for d in raw.decode("/cts/point")] == ["accepted"] * POINTS
    # Foxglove and every other MCAP reader open it: every channel has a schema.
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    encodings = {s.encoding for s in summary.schemas.values()}
    assert encodings == {"jsonschema"}
    assert {c.topic for c in summary.channels.values()} >= {
        "/cts/point",
        "/foxglove/log",
        "/cts/pose",
    }


def test_run_refuses_to_start_with_a_refused_point(tmp_path, capsys):
    text = MATRIX.replace(
        "{x_mm: 60, y_mm: -40, alpha_deg: 2}", "{x_mm: 60, y_mm: 30, alpha_deg: 2}"
    )
    matrix = write_matrix(tmp_path, text)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 3
    assert "run R2 point 2" in err and "nothing moved" in err
    assert not log.exists()


def test_skip_unsafe_logs_the_refused_point_as_skipped(tmp_path, capsys):
    text = MATRIX.replace(
        "{x_mm: 60, y_mm: -40, alpha_deg: 2}", "{x_mm: 60, y_mm: 30, alpha_deg: 2}"
    )
    matrix = write_matrix(tmp_path, text)
    log = tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--log",
        str(log),
        "--skip-unsafe",
    )
    assert code == 0, err
    points = read_log(log).decode("/cts/point")
    skipped = [p for p in points if p["decision"] == "skipped"]
    assert [(p["run"], p["index"]) for p in skipped] == [("R2", 2)]
    assert (
        skipped[0]["reason"].startswith("refused by the plan:") and skipped[0]["measured"] is None
    )
    # It was never moved to.
    moves = [(c["run"], c["index"]) for c in read_log(log).decode("/cts/command")]
    assert ("R2", 2) not in moves


def test_resume_with_redo_skipped_runs_the_skipped_points_again(tmp_path, capsys):
    text = MATRIX.replace(
        "{x_mm: 60, y_mm: -40, alpha_deg: 2}", "{x_mm: 60, y_mm: 30, alpha_deg: 2}"
    )
    matrix = write_matrix(tmp_path, text)
    first, second, third = (tmp_path / f"{k}.mcap" for k in ("first", "second", "third"))
    run = ("run", str(matrix), "--driver", "sim:inf", "--yes", "--skip-unsafe")
    assert run_cli(capsys, *run, "--log", str(first))[0] == 0
    # Plain resume: the skipped point is done, nothing is left; the banner says so, and how
    # to have it done again (issue 23 item 6).
    code, out, err = run_cli(capsys, *run, "--resume", str(first), "--log", str(second))
    assert code == 0 and [d["decision"] for d in read_log(second).decode("/cts/point")] == []
    assert (
        "0 of 5 points to do (4 accepted before, 1 skipped before and not redone: "
        "--redo-skipped runs them again)"
    ) in out
    assert f"resume: {first}: ended completed (4 accepted, 1 skipped, 0 not done)" in err
    # --redo-skipped (from the newest log): it is to do again (still refused by the plan,
    # so skipped again).
    code, out, err = run_cli(
        capsys, *run, "--resume", str(second), "--redo-skipped", "--log", str(third)
    )
    assert code == 0, err
    again = read_log(third).decode("/cts/point")
    assert [(d["run"], d["index"], d["decision"], d["attempt"]) for d in again] == [
        ("R2", 2, "skipped", 2)
    ]
    assert "0 accepted (0 out of tolerance), 1 skipped" in out
    # (refused by the plan, it is logged as skipped again without being moved to)
    assert "0 of 5 points to do (4 accepted before; the 1 skipped before are to do again)" in out


def test_resume_says_how_an_aborted_log_ended(tmp_path, capsys, monkeypatch):
    """Issue 23 item 6: not `finished cleanly` (the file's framing) but how the session
    ended: aborted, why, by whom, where the rig was left, and what it left to do."""
    matrix = write_matrix(tmp_path)
    first, second = tmp_path / "first.mcap", tmp_path / "second.mcap"
    monkeypatch.setattr("sys.stdin", io.StringIO("home\ngo\na\nb\ns\n"))  # abort at point 2
    run = ("run", str(matrix), "--driver", "sim:inf", "--operator", "alice")
    code, _, err = run_cli(capsys, *run, "--log", str(first))
    assert code == 1 and "cts: aborted: aborted by alice at R1 point 2; the rig stayed at x" in err
    code, out, err = run_cli(capsys, *run, "--yes", "--resume", str(first), "--log", str(second))
    assert code == 0, err
    assert "finished cleanly" not in err
    assert f"resume: {first}: ended aborted: aborted by alice at R1 point 2; the rig stayed " in err
    assert "(1 accepted, 0 skipped, 4 not done)" in err
    assert "4 of 5 points to do (1 accepted before), about" in out


def test_redo_skipped_needs_a_resume(tmp_path, capsys):
    code, _, err = run_cli(
        capsys,
        "run",
        str(write_matrix(tmp_path)),
        "--driver",
        "sim:inf",
        "--yes",
        "--redo-skipped",
        "--log",
        str(tmp_path / "x.mcap"),
    )
    assert code == 2 and "--redo-skipped continues a campaign: give --resume LOG" in err


def test_never_overwrites_a_log(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    log.write_bytes(b"precious")
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 2 and "never overwritten" in err
    assert log.read_bytes() == b"precious"


@pytest.mark.parametrize(
    ("driver", "code", "text"),
    [("bogus", 2, "driver 'bogus'"), ("serial:/nonexistent/tty", 1, "cannot connect")],
)
def test_bad_driver(tmp_path, capsys, driver, code, text):
    matrix = write_matrix(tmp_path)
    got, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        driver,
        "--yes",
        "--yes-on-real-hardware",
        "--log",
        str(tmp_path / "l.mcap"),
    )
    assert got == code and text in err and "Traceback" not in err


def test_resume_runs_only_what_is_left_and_names_the_earlier_log(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    first = tmp_path / "first.mcap"
    # A first session that the operator aborted at the third point.
    stdin = "home\n" + "go\n" + "a\n" + "s\n" + "b\n"  # home, conditions, then three points
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--log",
            str(first),
            "--operator",
            "alice",
        ],
        input=stdin,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert f"--resume {first}" in proc.stderr
    second = tmp_path / "second.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--resume",
        str(first),
        "--log",
        str(second),
    )
    assert code == 0, err
    raw = read_log(second)
    assert raw.metadata["cts"]["resumes"] == "first.mcap"
    assert raw.metadata["cts"]["resumes_sha256"] == hashlib.sha256(first.read_bytes()).hexdigest()
    done_first = [
        (p["run"], p["index"], p["decision"]) for p in read_log(first).decode("/cts/point")
    ]
    done_second = [(p["run"], p["index"], p["decision"]) for p in raw.decode("/cts/point")]
    assert done_first == [("R1", 1, "accepted"), ("R1", 2, "skipped"), ("R1", 3, "aborted")]
    assert done_second == [("R1", 3, "accepted"), ("R2", 1, "accepted"), ("R2", 2, "accepted")]
    # The aborted point's attempts continue counting.
    assert raw.decode("/cts/point")[0]["attempt"] == 2


def test_resume_with_a_changed_matrix_is_refused_under_yes(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    first = tmp_path / "first.mcap"
    code, _, _ = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(first)
    )
    assert code == 0
    matrix.write_text(MATRIX.replace("settle_s: 0.2", "settle_s: 0.3", 1))
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--resume",
        str(first),
        "--log",
        str(tmp_path / "b.mcap"),
    )
    assert code == 2
    assert "-    settle_s: 0.2" in err and "+    settle_s: 0.3" in err
    assert "resume without --yes to decide" in err


def test_resume_with_a_changed_trajectory_csv_is_refused_under_yes(tmp_path, capsys):
    # The YAML stays byte for byte the same; only the CSV it names changes.
    (tmp_path / "traj").mkdir()
    csv = tmp_path / "traj" / "release.csv"
    csv.write_text("x_mm,y_mm,alpha_deg\n0,-5,0\n10,-10,0\n")
    matrix = write_matrix(
        tmp_path,
        MATRIX
        + """\
  - id: T
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 4
    points:
      - csv: traj/release.csv
""",
    )
    first = tmp_path / "first.mcap"
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(first)
    )
    assert code == 0, err
    resume = ("run", str(matrix), "--driver", "sim:inf", "--yes", "--resume", str(first))
    code, _, err = run_cli(capsys, *resume, "--log", str(tmp_path / "same.mcap"))
    assert code == 0 and "since the logged session" not in err  # nothing to confirm
    csv.write_text("x_mm,y_mm,alpha_deg\n0,-5,0\n15,-10,0\n")
    again = (*resume[:-1], str(tmp_path / "same.mcap"))  # the campaign's newest log
    code, _, err = run_cli(capsys, *again, "--log", str(tmp_path / "b.mcap"))
    assert code == 2 and not (tmp_path / "b.mcap").exists()
    assert "the trajectory CSV traj/release.csv changed since the logged session" in err
    assert "-10,-10,0" in err and "+15,-10,0" in err
    assert "resume without --yes to decide" in err


def test_resume_of_another_campaign_is_refused(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    first = tmp_path / "first.mcap"
    run_cli(capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(first))
    other = write_matrix(tmp_path, MATRIX.replace("campaign: runner-test", "campaign: other"))
    code, _, err = run_cli(
        capsys,
        "run",
        str(other),
        "--yes",
        "--resume",
        str(first),
        "--log",
        str(tmp_path / "x.mcap"),
    )
    assert code == 2 and "is a log of campaign 'runner-test', not 'other'" in err


def test_demo_is_the_readme_main_job(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "campaign",
            "demo",
            "--driver",
            "sim:inf",
            "--log",
            str(tmp_path / "d.mcap"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "4 accepted" in proc.stdout
    assert read_log(tmp_path / "d.mcap").complete


def _accepted(log):
    return [
        (p["run"], p["index"])
        for p in read_log(log).decode("/cts/point")
        if p["decision"] == "accepted"
    ]


@pytest.mark.long_running
def test_kill_9_at_random_moments_then_resume_loses_nothing(tmp_path):
    """kill -9 during a real-time run, then resume from the cut-off log; repeated.

    The moments are drawn relative to the campaign's progress (after k decisions,
    then a random fraction of a second), so that a loaded machine still kills in
    the middle of campaigns.
    """
    matrix = write_matrix(tmp_path)
    rng = random.Random(11)
    cut_mid_campaign = 0
    # Every k of 0-4 decisions before the kill once; CI (the soak) goes round again.
    for n in range(8 if os.environ.get("CI") else 5):
        after_decisions, extra_s = n % 5, rng.uniform(0.0, 0.4)
        log = tmp_path / f"killed-{n}.mcap"
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "campaign",
                "run",
                str(matrix),
                "--driver",
                "sim:30",
                "--yes",
                "--log",
                str(log),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=tmp_path,
        )
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            if log.exists() and len(_accepted(log)) >= after_decisions:
                break
            time.sleep(0.02)
        time.sleep(extra_s)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        if not log.exists():
            continue  # killed before the log was created: nothing to resume
        before = read_log(log)  # never raises
        if "cts" not in before.metadata:  # killed before the header was on disk
            assert not before.decode("/cts/point")
            refused = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "campaign",
                    "run",
                    str(matrix),
                    "--yes",
                    "--resume",
                    str(log),
                ],
                capture_output=True,
                text=True,
                cwd=tmp_path,
                timeout=120,
                check=False,
            )
            assert refused.returncode == 2 and "run again without --resume" in refused.stderr
            continue
        done = set(_accepted(log))
        cut_mid_campaign += 0 < len(done) < 5 and not before.complete
        resumed = tmp_path / f"resumed-{n}.mcap"
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "campaign",
                "run",
                str(matrix),
                "--driver",
                "sim:inf",
                "--yes",
                "--resume",
                str(log),
                "--log",
                str(resumed),
            ],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=120,
            check=False,
        )
        assert result.returncode == 0, result.stderr
        after = _accepted(resumed)
        assert not done & set(after), "a point was done twice"
        assert done | set(after) == {("R1", 1), ("R1", 2), ("R1", 3), ("R2", 1), ("R2", 2)}
        assert len(after) == len(set(after))
    assert cut_mid_campaign >= 3  # the kills really struck in the middle of campaigns


def test_json_of_the_decisions_is_plain(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    run_cli(capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log))
    first = read_log(log).messages["/cts/point"][0][1]
    decoded = json.loads(first)
    assert set(decoded["commanded"]) == {"x_mm", "y_mm", "alpha_deg", "dx_mm", "dyf_mm", "dym_mm"}


NEAR_PARK = """\
campaign: can-run
runs:
  - id: C
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.1
    points:
      - {x_mm: 272, y_mm: -10, alpha_deg: 0}
      - {x_mm: 270, y_mm: -11, alpha_deg: 0.1}
"""


def test_run_over_virtual_can_with_the_firmware_in_process(tmp_path, capsys):
    """The whole stack on a CAN bus without hardware (real time: points next to park)."""
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "can.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "can:virtual:cts-run-test",
        "--sim-firmware",
        "--yes",
        "--log",
        str(log),
    )
    assert code == 0, err
    raw = read_log(log)
    assert raw.metadata["cts"]["driver"] == "can:virtual:cts-run-test"
    assert [p["decision"] for p in raw.decode("/cts/point")] == ["accepted", "accepted"]
    assert all(p["in_tolerance"] for p in raw.decode("/cts/point"))


def test_sim_firmware_needs_a_virtual_can_driver_for_run(tmp_path, capsys):
    matrix = write_matrix(tmp_path, NEAR_PARK)
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--sim-firmware", "--yes", "--log", str(tmp_path / "x.mcap")
    )
    assert code == 2 and "--sim-firmware needs --driver can:virtual:CHANNEL" in err


def test_two_sessions_of_one_campaign_cannot_run_at_once(tmp_path, capsys):
    from campaign.log import locked_chain

    matrix = write_matrix(tmp_path)
    first = tmp_path / "first.mcap"
    run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--log",
        str(first),
        "--operator",
        "x",
        "--yes",
    )
    resume = ("run", str(matrix), "--driver", "sim:inf", "--yes", "--resume", str(first))
    # Another session is resuming the same log (or still writing it): it holds the lock.
    with locked_chain([first]):
        code, _, err = run_cli(capsys, *resume, "--log", str(tmp_path / "second.mcap"))
    assert code == 2 and "in use by another cts session" in err and "nothing moved" in err
    assert not (tmp_path / "second.mcap").exists()
    code, _, err = run_cli(capsys, *resume, "--log", str(tmp_path / "third.mcap"))
    assert code == 0, err  # the lock went with the other session


def test_a_log_being_written_cannot_be_resumed(tmp_path):
    from campaign.log import CampaignLocked, LogWriter, locked_chain

    live = tmp_path / "live.mcap"
    with LogWriter(live) as log:
        log.publish()
        with pytest.raises(CampaignLocked):
            with locked_chain([live]):
                pass
    with locked_chain([live]):  # finished: free
        pass


def test_analysis_refuses_a_log_given_twice_and_flags_points_accepted_twice(tmp_path, capsys):
    matrix = write_matrix(tmp_path)
    first = tmp_path / "first.mcap"
    code, _, _ = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(first)
    )
    assert code == 0
    code, _, err = run_cli(capsys, "analyze", str(first), str(tmp_path / "." / "first.mcap"))
    assert code == 2 and "is given twice" in err
    # Two whole sessions of one campaign (as two resumes of one log would leave): every
    # point accepted twice, and the analysis says so.
    second = tmp_path / "second.mcap"
    code, _, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(second)
    )
    assert code == 0
    code, out, err = run_cli(capsys, "analyze", str(first), str(second), "--format", "json")
    warnings = json.loads(out)["warnings"]
    assert any("was accepted 2 times" in w for w in warnings)

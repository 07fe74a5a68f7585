"""Captive trajectories flown through the rig on the simulator, end to end."""

import io
import itertools
import math

import numpy as np
import pytest
from trajectory_support import daq_process, records, simulated_daq, write_matrix

from campaign.analysis import load
from campaign.cli import main
from campaign.daq.sim import coefficients as sim_coefficients
from campaign.daq.sim import fly_offline
from campaign.errors import RunFailed
from campaign.log import SAMPLE, read_log
from campaign.runner import RunRequest, TerminalOperator, run_campaign
from cts_core.clearance import pose_clearance
from cts_core.scene import scene_for
from cts_core.trajectory import Coefficients, ModelPose, State, fly, model_pose
from schemas.expand import load_matrix
from schemas.rig import load_rig_file


def cli(*args):
    with pytest.raises(SystemExit) as info:
        main([str(a) for a in args])
    return info.value.code or 0


def fly_cli(matrix, log, *extra):
    return cli("run", matrix, "--driver", "sim:inf", "--yes", "--log", log, *extra)


def at_pose(pose):
    cn, ca, cm, _ = sim_coefficients(pose["x_mm"], pose["y_mm"], pose["alpha_deg"])
    return Coefficients(cn, ca, cm)


def sample_clearances(log, matrix):
    """The clearance of every potentiometer sample of the log, as the collision check sees
    the pose (theta 0)."""
    rig = load_rig_file(str(matrix.parent / "fast.yaml"))[0].to_rig()
    s = read_log(log).decode(SAMPLE.topic)
    mm = np.array([[x["dx_mm"], x["dyf_mm"], x["dym_mm"]] for x in s])
    c = pose_clearance(scene_for(rig), mm[:, 0], mm[:, 1], mm[:, 2], np.zeros(len(mm)))
    return c.clearance_mm, scene_for(rig).margin_mm


def test_the_flown_trajectory_is_the_model_offline_within_the_positioning_error(tmp_path, capsys):
    with simulated_daq() as where:
        matrix = write_matrix(tmp_path, where, method="rk4", dt_s="0.02")
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    steps, (end,) = records(tmp_path / "t.mcap")
    trajectory = load_matrix(matrix).runs[0].trajectory
    # It falls to the lower wall, where it ends by the trajectory's margin, well before 0.6 s.
    assert end["reason"].startswith("the envelope:") and "lower wall" in end["reason"]
    assert 0.3 < end["last"]["t_s"] < 0.55 and len(steps) == end["evaluations"]
    # The loads were reduced to the simulated store's coefficients at the measured poses
    # (the DAQ rounds its loads to 0.1 mN and 1 uN m: a few 1e-6 of the coefficients).
    for r in steps:
        c = at_pose(r["measured"])
        assert (r["coefficients"]["cn"], r["coefficients"]["ca"], r["coefficients"]["cm"]) == (
            pytest.approx((c.cn, c.ca, c.cm), abs=2e-5)
        )
    # Integrated offline at those measured poses, the model gives the flown states.
    replay = trajectory.stepper()
    for r in steps:
        pending = replay.pending
        assert pending.number == r["evaluation"]
        for key in ("x_m", "z_m", "theta_deg", "w_m_s"):
            assert pending.state.as_json()[key] == pytest.approx(
                r["state"][key], rel=1e-4, abs=1e-6
            )
        # Each commanded pose is the logged state's pose (x->x, z->y, alpha the incidence).
        logged = State(
            r["state"]["t_s"],
            r["state"]["x_m"],
            r["state"]["z_m"],
            math.radians(r["state"]["theta_deg"]),
            r["state"]["u_m_s"],
            r["state"]["w_m_s"],
            math.radians(r["state"]["q_deg_s"]),
        )
        pose = model_pose(trajectory.model, trajectory.carriage, logged)
        c = r["commanded"]
        assert (c["x_mm"], c["y_mm"], c["alpha_deg"]) == pytest.approx(
            (pose.x_mm, pose.y_mm, pose.alpha_deg), abs=1e-9
        )
        replay.take(at_pose(r["measured"]))
    # Against the model flown with no rig at all, the flown trajectory differs by no more
    # than the rig's positioning error explains: the model flown with every pose off by
    # the largest error seen, each way, brackets it.
    flown = load([tmp_path / "t.mcap"]).trajectories[0].states
    worst = {k: max(abs(r["error"][k]) for r in steps) for k in ("x_mm", "y_mm", "alpha_deg")}
    assert 0 < worst["y_mm"] < 0.05 and 0 < worst["alpha_deg"] < 0.01

    def shifted(sx, sy, sa):
        def aerodynamics(p):
            moved = {"x_mm": p.x_mm + sx * worst["x_mm"], "y_mm": p.y_mm + sy * worst["y_mm"]}
            return at_pose({**moved, "alpha_deg": p.alpha_deg + sa * worst["alpha_deg"]})

        t = trajectory
        return fly(t.model, t.carriage, t.method, t.dt_s, t.ends, aerodynamics).states

    offline = fly_offline(trajectory).states
    n = len(flown)
    explained = {
        k: max(
            max(
                abs(getattr(a, k) - getattr(b, k))
                for a, b in zip(shifted(*signs)[:n], offline, strict=False)
            )
            for signs in itertools.product((-1, 1), repeat=3)
        )
        for k in ("x_m", "z_m", "theta_deg")
    }
    for k in ("x_m", "z_m", "theta_deg"):
        differs = max(abs(f - getattr(o, k)) for f, o in zip(flown[k], offline, strict=False))
        assert differs <= explained[k], (k, differs, explained[k])
    assert max(abs(f - o.z_m) for f, o in zip(flown["z_m"], offline, strict=False)) > 0
    # No sample of the whole run came closer to a wall than the rig's margin allows.
    clearance, margin = sample_clearances(tmp_path / "t.mcap", matrix)
    assert clearance.min() >= margin - 0.05


def test_a_trajectory_into_the_parent_ends_at_the_envelope_and_never_enters_it(tmp_path, capsys):
    # The ejector pulls the store up into the pylon, 6 mm above it at the carriage.
    edits = {
        "force_N: 40000, moment_Nm: -2000": "force_N: -20000, moment_Nm: 0",
        "force_N: 30000, moment_Nm: -1500": "force_N: -20000, moment_Nm: 0",
    }
    with simulated_daq() as where:
        matrix = write_matrix(tmp_path, where, margin_mm="0", **edits)
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    steps, (end,) = records(tmp_path / "t.mcap")
    assert end["reason"].startswith("the envelope: the gate refused the leg to the next pose")
    assert "parent" in end["reason"], end["reason"]
    assert steps[-1]["state"]["z_m"] > 0  # it rose towards the parent
    clearance, margin = sample_clearances(tmp_path / "t.mcap", matrix)
    assert clearance.min() >= margin - 0.05
    assert clearance.min() < margin + 1.0  # it did come up to the envelope
    # The pose it stopped at is the last one measured: nothing moved past it.
    out = capsys.readouterr().out
    assert "Trajectory of run T01 ended: the envelope" in out


def script_run(tmp_path, matrix, answers, log="t.mcap"):
    stdout = io.StringIO()
    operator = TerminalOperator("tester", stdin=io.StringIO(answers), stdout=stdout)
    run_campaign(
        RunRequest(matrix=matrix, rig=None, driver="sim:inf", log=tmp_path / log, operator=operator)
    )
    return stdout.getvalue()


def test_step_by_step_then_stopped_by_the_operator(tmp_path, capsys):
    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2")
        # home, the tunnel set, 'step', three confirmations, continuous... no: stop here.
        prompts = script_run(tmp_path, matrix, "home\ngo\nstep\n\n\n\ns\n")
    steps, (end,) = records(tmp_path / "t.mcap")
    assert len(steps) == 4 and end["reason"] == "stopped by tester"
    assert prompts.count("[Enter] next step, [c]ontinuous, [s]top the trajectory here") == 4
    # Its point is done: the decision is accepted with the reason.
    points = read_log(tmp_path / "t.mcap").decode("/cts/point")
    assert [p["decision"] for p in points] == ["accepted"]
    assert points[-1]["reason"] == "trajectory ended: stopped by tester"
    assert points[-1]["attempt"] == 4


def test_continuous_after_stepping_flies_to_the_end(tmp_path, capsys):
    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2", time_s="0.1")
        script_run(tmp_path, matrix, "home\ngo\nstep\n\nc\n")
    steps, (end,) = records(tmp_path / "t.mcap")
    # ab2: two rig poses for its first step (Heun's), one for each after.
    assert end["reason"] == "time 0.1 s reached" and len(steps) == 11
    assert steps[-1]["completed"]["t_s"] == pytest.approx(0.1)


def test_aborted_then_resumed_gives_the_same_trajectory_step_for_step(tmp_path, capsys):
    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="heun", time_s="0.16")
        # Abort at the fifth pose's confirmation, the movers staying where they are.
        stayed = "T01 point 1 aborted by tester at rig pose 5; the rig stayed at x "
        with pytest.raises(RunFailed, match=stayed):
            script_run(tmp_path, matrix, "home\ngo\nstep\n\n\n\n\nb\ns\n", "first.mcap")
        steps, ends = records(tmp_path / "first.mcap")
        assert len(steps) == 5 and not ends
        points = read_log(tmp_path / "first.mcap").decode("/cts/point")
        assert [p["decision"] for p in points] == ["aborted"]
        # Resumed: no new word is needed for a trajectory already under way... but the
        # tunnel is set again, and the operator flies it on continuously.
        code = fly_cli(matrix, tmp_path / "second.mcap", "--resume", tmp_path / "first.mcap")
        assert code == 0
        assert fly_cli(matrix, tmp_path / "whole.mcap") == 0
    resumed, (end,) = records(tmp_path / "first.mcap", tmp_path / "second.mcap")
    whole, (whole_end,) = records(tmp_path / "whole.mcap")
    assert [r["evaluation"] for r in resumed] == list(range(len(whole)))
    for a, b in zip(resumed, whole, strict=True):
        assert a["state"] == b["state"] and a["coefficients"] == b["coefficients"]
        assert a["next"] == b["next"]
    assert end == whole_end
    out = capsys.readouterr().out
    assert "Resumed from the log: 5 rig poses flown" in out
    # The banner counts what is left to fly: 32 rig poses (heun: two a step), 5 flown.
    banners = [line for line in out.splitlines() if line.startswith("Campaign ")]
    assert [b.split(" acquisitions (")[0].rsplit(" ", 1)[1] for b in banners] == ["32", "27", "32"]


def test_the_analysis_gives_the_trajectory_its_plots_and_tables(tmp_path, capsys, monkeypatch):
    with simulated_daq() as where:
        matrix = write_matrix(tmp_path, where, method="ab2", time_s="0.2")
        # The prediction: the model flown offline, no rig, written as a CSV.
        predicted = fly_offline(load_matrix(matrix).runs[0].trajectory).states
        rows = ["t_s,x_m,z_m,theta_deg"] + [
            f"{s.t_s},{s.x_m},{s.z_m},{s.theta_deg}" for s in predicted
        ]
        (tmp_path / "trajectory-prediction.csv").write_text("\n".join(rows) + "\n")
        text = matrix.read_text().replace(
            "      end: {", "      prediction: trajectory-prediction.csv\n      end: {"
        )
        matrix.write_text(text)
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    out = tmp_path / "report"
    import campaign.analysis.export as export

    traced = []
    real_traces = export.plot_traces
    monkeypatch.setattr(
        export, "plot_traces", lambda s, row, *a: traced.append(row) or real_traces(s, row, *a)
    )
    assert cli("analyze", tmp_path / "t.mcap", "--out", out) == 0
    # The traces are of the last rig pose, over its own legs' move time (the decision's
    # move_s is the whole trajectory's).
    raw = read_log(tmp_path / "t.mcap")
    (decision,) = raw.decode("/cts/point")
    (row,) = traced
    last = [c["move_s"] for c in raw.decode("/cts/command") if c["attempt"] == decision["attempt"]]
    assert row["attempt"] == decision["attempt"] == 21 and last
    assert row["move_s"] == pytest.approx(sum(last)) and row["move_s"] < decision["move_s"]
    summary = __import__("json").loads((out / "summary.json").read_text())
    (t,) = summary["trajectories"]
    assert (t["run"], t["index"], t["ended"], t["steps"], t["rig_poses"]) == (
        "T01",
        1,
        "time 0.2 s reached",
        20,
        21,  # ab2: two rig poses for its first step
    )
    assert t["prediction"]["compared_steps"] == 21
    assert 0 < t["prediction"]["max_difference_z_m"] < 1e-3
    assert t["max_position_error_mm"] < 0.05
    import pandas as pd

    # The stated uncertainty of every rig pose, and the largest in the summary.
    stated = [r["uncertainty"]["position_mm"] for r in records(tmp_path / "t.mcap")[0]]
    assert t["max_position_uncertainty_mm"] == pytest.approx(max(stated)) and min(stated) > 0
    steps_table = pd.read_csv(out / "trajectory-steps.csv")
    assert steps_table["uncertainty_position_mm"].tolist() == pytest.approx(stated)
    states = pd.read_parquet(out / "trajectory.parquet")
    assert list(states["step"]) == list(range(21))
    assert states["z_m"].iloc[-1] == pytest.approx(t["last"]["z_m"])
    assert pd.read_csv(out / "trajectory-steps.csv")["evaluation"].tolist() == list(range(21))
    for png in ("trajectory-T01-1.png", "trajectory-envelope-T01-1.png"):
        assert (out / png).stat().st_size > 10_000
    # Its loads are drawn at every rig pose there; acquisition.png, the static points'
    # final measurements against the pose, would be one dot for a campaign of one trajectory.
    assert not (out / "acquisition.png").exists()
    assert "Captive trajectories" in capsys.readouterr().out


@pytest.mark.parametrize("method", ["euler", "ab2"])
def test_the_release_pose_is_the_carriage_and_alpha_is_the_incidence(tmp_path, capsys, method):
    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method=method, time_s="0.05")
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    steps, _ = records(tmp_path / "t.mcap")
    first = steps[0]["commanded"]
    assert (first["x_mm"], first["y_mm"], first["alpha_deg"]) == (0.0, 0.0, 0.0)
    for r in steps:
        s = r["state"]
        incidence = s["theta_deg"] - math.degrees(
            math.atan2(s["w_m_s"], 267.5898074127039 - s["u_m_s"])
        )
        assert r["commanded"]["alpha_deg"] == pytest.approx(incidence, abs=1e-9)
        assert r["incidence_deg"] == pytest.approx(incidence, abs=1e-9)
    assert ModelPose(0, 0, 0).as_json() == {"x_mm": 0, "y_mm": 0, "alpha_deg": 0}


def _records_so_far(log):
    """Step records of a log another process is writing (0 until it has its name)."""
    try:
        return sum(1 for r in read_log(log).decode("/cts/trajectory") if r["kind"] == "step")
    except Exception:  # not yet published, or caught mid-write: not yet
        return 0


@pytest.mark.long_running
def test_kill_minus_9_at_random_steps_then_resume_gives_the_same_trajectory(tmp_path):
    """cts killed (SIGKILL) twice at poses drawn at random, resumed each time: the finished
    trajectory is the uninterrupted one, state and coefficients of every pose bit for bit.
    The DAQ answers the loads at the commanded pose, so that the rig's positioning scatter
    (which a new session draws anew) does not enter: what is tested is the resume."""
    import random
    import signal
    import subprocess
    import sys
    import time

    with daq_process(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="heun", time_s="0.3")
        base = [
            sys.executable,
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--yes",
        ]
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        subprocess.run(
            [*base, "--log", str(tmp_path / "whole.mcap")], check=True, timeout=300, **quiet
        )
        whole, (whole_end,) = records(tmp_path / "whole.mcap")
        kills = sorted(random.Random(22).sample(range(3, len(whole) - 3), 2))
        logs = []
        for at in kills:
            log = tmp_path / f"session{len(logs) + 1}.mcap"
            resume = ["--resume", str(logs[-1])] if logs else []
            proc = subprocess.Popen([*base, *resume, "--log", str(log)], **quiet)
            done_before = len(records(*logs)[0]) if logs else 0
            deadline = time.monotonic() + 120
            while _records_so_far(log) + done_before < at and proc.poll() is None:
                assert time.monotonic() < deadline, "the session did not get there"
                time.sleep(0.01)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            logs.append(log)
        last = tmp_path / "last.mcap"
        subprocess.run(
            [*base, "--resume", str(logs[-1]), "--log", str(last)], check=True, timeout=300, **quiet
        )
    flown, ends = records(*logs, last)
    assert [r["evaluation"] for r in flown] == list(range(len(whole)))
    for a, b in zip(flown, whole, strict=True):
        assert (a["state"], a["coefficients"], a["next"]) == (
            b["state"],
            b["coefficients"],
            b["next"],
        )
    assert ends[-1]["reason"] == whole_end["reason"] and ends[-1]["last"] == whole_end["last"]
    # Each killed session flew part of it, and none of them ended it.
    for log in logs:
        steps, ended = records(log)
        assert steps and not ended
    assert len(records(last)[0]) > 0


def test_ctrl_c_in_continuous_flight_stops_the_movers_and_asks(tmp_path):
    """A Ctrl-C while flying continuously: the movers stop, the interrupt is logged, the
    operator goes on step by step; the pose it stopped on is flown again, its movers backed
    off first, along newly checked legs; then the operator stops the trajectory there."""
    import signal
    from dataclasses import dataclass, field

    from runner_support import QuietDisplay, ScriptedOperator, sim_session

    from campaign.runner.operator import Flying

    @dataclass
    class FlyingOperator(ScriptedOperator):
        flights: list[str] = field(default_factory=list)

        def fly(self, situation):
            self.asked.append(f"fly {situation}")
            return Flying(self.flights.pop(0)) if self.flights else Flying.ABORT

    class CtrlCAfter(QuietDisplay):
        def message(self, text):
            super().message(text)
            if text.startswith("  step 3 (rig pose 4):"):  # ab2: its first step takes two
                signal.raise_signal(signal.SIGINT)

    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2")
        rig = sim_session(tmp_path, text=matrix.read_text())
        operator = FlyingOperator(flights=["continuous", "step", "stop"])
        outcome = rig.run(operator, CtrlCAfter())
    assert outcome.accepted == 1 and not outcome.aborted
    assert [a for a in operator.asked if a.startswith("fly")] == [
        "fly start",
        "fly interrupted",
        "fly step",
    ]
    steps, (end,) = records(rig.log_path)
    assert [r["evaluation"] for r in steps] == list(range(6)) and end[
        "reason"
    ] == "stopped by script"
    raw = read_log(rig.log_path)
    events = [e["kind"] for e in raw.decode("/cts/event")]
    assert "interrupt" in events
    again = [c for c in raw.decode("/cts/command") if c["attempt"] == 6]
    assert again[0]["purpose"] == "backoff" and all(c["outcome"] == "done" for c in again)


def test_the_trajectory_path_in_the_foxglove_scene_is_valid_and_grows(tmp_path):
    """Each rig pose's dot and segment on /cts/markers: a valid foxglove.SceneUpdate, one
    entity per pose (so the path so far builds up), the segment from the pose before."""
    import jsonschema

    from campaign.log.channels import foxglove_schema

    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="euler", time_s="0.05")
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    validator = jsonschema.Draft202012Validator(foxglove_schema("SceneUpdate"))
    markers = read_log(tmp_path / "t.mcap").decode("/cts/markers")
    path = [m for m in markers if m["entities"][0]["id"].startswith("trajectory ")]
    steps, _ = records(tmp_path / "t.mcap")
    assert [m["entities"][0]["id"] for m in path] == [
        f"trajectory T01 1 {n}" for n in range(len(steps))
    ]
    for m, r in zip(path, steps, strict=True):
        validator.validate(m)
        (dot,) = m["entities"][0]["spheres"]
        assert dot["pose"]["position"]["x"] == pytest.approx(r["measured"]["x_mm"] / 1000, abs=1e-6)
        assert dot["pose"]["position"]["y"] == pytest.approx(r["measured"]["y_mm"] / 1000, abs=1e-6)
    assert path[0]["entities"][0]["lines"] == []  # the first pose has no segment before it
    segment = path[1]["entities"][0]["lines"][0]["points"]
    assert segment[0]["y"] == pytest.approx(steps[0]["measured"]["y_mm"] / 1000, abs=1e-6)
    assert segment[1]["y"] == pytest.approx(steps[1]["measured"]["y_mm"] / 1000, abs=1e-6)


def test_cts_demo_trajectory_flies_one_on_the_simulator(tmp_path, capsys):
    assert cli("demo", "--trajectory", "--driver", "sim:inf", "--log", tmp_path / "demo.mcap") == 0
    steps, (end,) = records(tmp_path / "demo.mcap")
    assert end["reason"].startswith("the envelope:") and len(steps) == end["evaluations"] > 20
    assert steps[0]["tunnel"]["source"] == "measured"  # its own simulated DAQ answered
    out = capsys.readouterr().out
    assert "Trajectory of run T01 ended: the envelope" in out
    assert cli("demo", "--trajectory", "--driver", "serial:/dev/null") == 2


@pytest.mark.parametrize(
    ("margin", "reason"),
    [
        ("0", "the next pose is outside the workspace: dx_mm="),
        ("5", "the workspace: the next pose is "),
    ],
)
def test_a_trajectory_that_pitches_past_the_workspace_ends_there(tmp_path, margin, reason):
    # An ejector with a huge nose-down moment: the store pitches so far that the X mover
    # would have to go past its stroke to hold P_M, or, with a margin, near its end.
    edits = {
        "force_N: 40000, moment_Nm: -2000": "force_N: 40000, moment_Nm: -300000",
        "force_N: 30000, moment_Nm: -1500": "force_N: 30000, moment_Nm: -300000",
        # Released 20 mm lower: the parent is then farther than the margins.
        "start: {x_mm: 0, y_mm: 0, alpha_deg: 0}": "start: {x_mm: 0, y_mm: -20, alpha_deg: 0}",
    }
    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(
            tmp_path, where, method="euler", dt_s="0.001", margin_mm=margin, **edits
        )
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    steps, (end,) = records(tmp_path / "t.mcap")
    assert end["reason"].startswith(reason), end["reason"]
    if margin == "5":
        assert (
            "from the X mover's stroke end -50 mm, within the trajectory's margin of 5 mm"
            in end["reason"]
        )
    # Every pose flown was inside the X mover's stroke (by the margin); the next was not.
    assert all(r["commanded"]["dx_mm"] >= -50 + float(margin) for r in steps)


BALANCE_LIMIT = "normal_force_N: {min: -100, max: 100, stop: true}"


@pytest.mark.parametrize(
    ("limit", "answers", "aborted"),
    [
        # The second rig pose's normal force (-8.20 N) is above -8.3 N: a failed acquisition,
        # run again at the same pose (the same loads), then skipped: the trajectory ends.
        ("normal_force_N: {max: -8.3}", {"step_failures": ["retry", "skip"]}, False),
        # With stop: true the rig is held, and the operator aborts: it stays where it is.
        ("normal_force_N: {max: -8.3, stop: true}", {"holds": ["abort"]}, True),
    ],
)
def test_a_balance_value_beyond_its_limit_fails_the_pose(tmp_path, limit, answers, aborted):
    """Issue 23's limits on acquired values hold at every rig pose of a trajectory: a value
    outside its limit is a failed acquisition, nothing integrated from it, nothing moved."""
    from dataclasses import dataclass

    from runner_support import QuietDisplay, ScriptedOperator, sim_session

    from campaign.runner.operator import Flying

    @dataclass
    class Flyer(ScriptedOperator):
        def fly(self, situation):
            return Flying.CONTINUOUS

    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2", **{BALANCE_LIMIT: limit})
        rig = sim_session(tmp_path, text=matrix.read_text())
        operator = Flyer(**answers)
        outcome = rig.run(operator, QuietDisplay())
    steps, ends = records(rig.log_path)
    assert [r["evaluation"] for r in steps] == [0]  # nothing taken from the failed pose
    raw = read_log(rig.log_path)
    done = [a for a in raw.decode("/cts/acquisition") if a["phase"] == "done"]
    failed = [a for a in done if not a["ok"]]
    assert [a["ok"] for a in done] == [True] + [False] * len(failed)
    assert failed[0]["problem"].startswith("outside its limits: normal_force_N -8.2")
    assert outcome.step_failed["acquire"] == len(failed) == (1 if aborted else 2)
    # Nothing moved after the failed pose's measurement: its legs are the last ones.
    assert {c["attempt"] for c in raw.decode("/cts/command") if c["run"] == "T01"} == {1, 2}
    if aborted:
        assert outcome.aborted and not ends
        assert "above its maximum -8.3 (stop); aborted by script" in outcome.reason
        assert "the rig stayed at x " in outcome.reason
        assert any("LIMIT EXCEEDED" in a for a in operator.asked)
    else:
        assert not outcome.aborted and outcome.accepted == 1
        (end,) = ends
        assert "outside its limits: normal_force_N -8.2" in end["reason"]
        assert end["reason"].endswith("skipped by script")


def test_a_ctrl_c_at_a_trajectory_prompt_asks_as_everywhere_and_parks(tmp_path):
    """At a real terminal: a Ctrl-C at the step prompt asks park, stay or cancel (cancel:
    the prompt again); park aborts with who, at which pose, and where the rig was left;
    `--resume` then flies on from the next pose."""
    import sys

    from terminal_support import Terminal

    CTRL_C_QUESTION = "Ctrl-C: abort the campaign? [p]ark the movers (checked move)"
    step_prompt = "[Enter] next step, [c]ontinuous, [s]top the trajectory here, a[b]ort?"
    with daq_process(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="heun", time_s="0.04")
        log = tmp_path / "t.mcap"
        base = [sys.executable, "-m", "campaign", "run", str(matrix), "--driver", "sim:inf"]
        term = Terminal([*base, "--log", str(log), "--operator", "alice"], cwd=tmp_path)
        term.expect("Type 'home' to reference them, or 'abort':")
        term.send("home")
        term.expect("Type 'go' when done, or 'abort':")
        term.send("go")
        term.expect("Type 'go' to fly it continuously")
        term.send("step")
        term.expect(step_prompt)
        term.ctrl_c()
        term.expect(CTRL_C_QUESTION)
        term.send("c")  # cancel: the step prompt again, nothing decided
        term.expect(step_prompt)
        term.send("")
        term.expect(step_prompt)
        term.ctrl_c()
        term.expect(CTRL_C_QUESTION)
        term.send("p")
        term.expect(
            "cts: aborted: Ctrl-C at the trajectory's step prompt: aborted by alice at "
            "T01 point 1; the rig parked"
        )
        assert term.wait() == 1
        steps, ends = records(log)
        assert [r["evaluation"] for r in steps] == [0, 1] and not ends
        raw = read_log(log)
        (point,) = raw.decode("/cts/point")
        assert point["decision"] == "aborted" and point["measured"] is not None
        assert raw.decode("/cts/command")[-1]["purpose"] == "park"
        code = fly_cli(matrix, tmp_path / "again.mcap", "--resume", log)
    assert code == 0
    again, (end,) = records(tmp_path / "again.mcap")
    assert again[0]["evaluation"] == 2 and end["reason"] == "time 0.04 s reached"


def test_every_rig_pose_carries_its_measured_pose_s_uncertainty_as_a_point_does(tmp_path, capsys):
    """Issue 21 beside issue 22: each rig pose's record has the measured pose's standard
    uncertainty (cts_core.uncertainty.pose_uncertainty, from that pose's own settle
    samples) and its verdict, as every /cts/point does; the trajectory's decision carries
    its last pose's (the analysis's figures of it: the analysis test)."""
    from campaign.runner.measurement import measurement_uncertainty, settled_movers

    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2", time_s="0.05", settle_s="0.2")
        assert fly_cli(matrix, tmp_path / "t.mcap") == 0
    raw = read_log(tmp_path / "t.mcap")
    steps, _ = records(tmp_path / "t.mcap")
    rig = load_rig_file(str(tmp_path / "fast.yaml"))[0].to_rig()
    settles = {}
    for s in raw.decode(SAMPLE.topic):
        if s["run"] == "T01" and s["phase"] == "settle":
            settles.setdefault(s["attempt"], []).append((s["dx_mm"], s["dyf_mm"], s["dym_mm"]))
    assert len(steps) == 6
    for r in steps:
        samples = settles[r["attempt"]]
        assert len(samples) >= 5  # the settle's own spread counts, not the record's noise
        u = measurement_uncertainty(rig, settled_movers(samples), 0.0, samples)
        stated = r["uncertainty"]
        assert (stated["x_mm"], stated["y_mm"], stated["alpha_deg"]) == pytest.approx(
            (u.x_mm, u.y_mm, u.alpha_deg), rel=1e-12
        )
        assert stated["position_mm"] > 0 and r["in_tolerance"] in (True, False, "undecided")
    (decision,) = raw.decode("/cts/point")
    assert decision["uncertainty"] == steps[-1]["uncertainty"]
    assert decision["in_tolerance"] == steps[-1]["in_tolerance"]
    assert " ± " in capsys.readouterr().out  # each pose's line says it


def test_a_trajectory_whose_rig_another_host_takes_stops_without_a_question(tmp_path):
    """NAK CONTROLLER (another host holds the rig) latches the driver for every point: the
    trajectory's fault path took only three of the five faults after which nothing can be
    sent, and would have asked the operator to recover a rig that is not its own."""
    from dataclasses import dataclass, field

    from runner_support import ScriptedOperator, sim_session

    from campaign.runner.operator import Flying
    from drivers.messages import Nak, Op, Reply

    @dataclass
    class FlyingOperator(ScriptedOperator):
        flights: list[str] = field(default_factory=list)

        def fly(self, situation):
            self.asked.append(f"fly {situation}")
            return Flying(self.flights.pop(0)) if self.flights else Flying.ABORT

    with simulated_daq(pose="commanded") as where:
        matrix = write_matrix(tmp_path, where, method="ab2")
        rig = sim_session(tmp_path, text=matrix.read_text())
        device = rig.driver.link.device
        original, moves = device.handle, itertools.count()

        def handle(seq, command, connection=0):
            if command.op is Op.MOVE and next(moves) == 8:  # a few rig poses in
                return Reply(nak=Nak.CONTROLLER)
            return original(seq, command, connection)

        device.handle = handle
        operator = FlyingOperator(recoveries=["retry"], flights=["continuous"])
        outcome = rig.run(operator)
    assert outcome.aborted and "nothing more can be sent" in outcome.reason, outcome.reason
    assert "NotController" in outcome.reason
    assert operator.recoveries == ["retry"]  # never asked to recover the other host's rig

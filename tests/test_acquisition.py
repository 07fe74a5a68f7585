"""The acquire and conditions steps in a campaign session on the simulated rig: the data and
the tunnel's conditions at every point, every failure asked about and logged, kill and resume."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from runner_support import QuietDisplay, ScriptedOperator, sim_session

from campaign.cli import main
from campaign.daq.sim import serve_tcp
from campaign.log.reader import read_log
from campaign.runner.operator import AutoOperator

REPO = Path(__file__).resolve().parent.parent

MATRIX = """\
campaign: daq-test
defaults:
  settle_s: 0
{steps}
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {{x_mm: 10, y_mm: -5, alpha_deg: 0.5}}
      - {{x_mm: 20, y_mm: -10, alpha_deg: 1}}
"""

# A DAQ whose behaviour a test writes: `body` runs with `req` (the request) and must print.
DAQ = f"""#!{sys.executable} -S
import json, os, sys, time
req = json.load(sys.stdin)
def count(name):
    n = int(open(name).read()) + 1 if os.path.exists(name) else 1
    open(name, "w").write(str(n))
    return n
"""


def daq(folder, body, name="daq.py"):
    path = Path(folder) / name
    path.write_text(DAQ + body + "\n")
    path.chmod(0o755)
    return f"./{name}"


def loads_body(extra=""):
    return extra + (
        "print(json.dumps({'values': {'normal_force_N': 100 * req['measured']['alpha_deg'],"
        " 'index': req['index']}, 'message': 'balance ok'}))"
    )


def session(tmp_path, acquire=None, conditions=None, tolerance=None):
    steps = ""
    if acquire:
        steps += f"  acquire: {json.dumps(acquire)}\n"
    if conditions:
        steps += f"  conditions: {json.dumps(conditions)}\n"
    if tolerance:
        steps += f"  conditions_tolerance: {json.dumps(tolerance)}\n"
    return sim_session(tmp_path, text=MATRIX.format(steps=steps.rstrip("\n")))


def log_of(rig):
    raw = read_log(rig.log_path)
    done = [a for a in raw.decode("/cts/acquisition") if a["phase"] == "done"]
    started = [a for a in raw.decode("/cts/acquisition") if a["phase"] == "started"]
    points = [(p["index"], p["attempt"], p["decision"]) for p in raw.decode("/cts/point")]
    return raw, started, done, points


def test_every_point_gets_its_acquisition_before_the_decision(tmp_path):
    rig = session(tmp_path, acquire={"command": [daq(tmp_path, loads_body())], "timeout_s": 10})
    display = QuietDisplay()
    outcome = rig.run(AutoOperator(simulator=True), display=display)
    assert outcome.accepted == 2 and not outcome.aborted
    raw, started, done, points = log_of(rig)
    assert points == [(1, 1, "accepted"), (2, 1, "accepted")]
    assert [(a["index"], a["acquisition"], a["ok"]) for a in done] == [(1, 1, True), (2, 1, True)]
    first = done[0]
    assert first["reply"]["values"]["index"] == 1.0
    measured_alpha = first["request"]["measured"]["alpha_deg"]
    assert measured_alpha == pytest.approx(0.5, abs=0.01)
    assert measured_alpha == raw.decode("/cts/point")[0]["measured"]["alpha_deg"]
    assert first["reply"]["values"]["normal_force_N"] == pytest.approx(100 * measured_alpha)
    assert first["exit_code"] == 0 and first["retry_of"] is None and first["resumed"] is False
    assert len(started) == 2
    # the acquisition comes between the measurement and the decision, in log order
    kinds = [
        k
        for _, k in sorted(
            [(t, "acq") for t, _ in raw.messages["/cts/acquisition"]]
            + [(t, "point") for t, _ in raw.messages["/cts/point"]]
        )
    ]
    assert kinds == ["acq", "acq", "point", "acq", "acq", "point"]
    assert any("DAQ acquisition 1: ok" in m and "balance ok" in m for m in display.messages)
    assert any(f"normal_force_N {100 * measured_alpha:.6g}" in m for m in display.messages)


@pytest.mark.parametrize(
    "body, problem",
    [
        ("sys.exit(3)", "exited with code 3"),
        ("print('not json')", "malformed reply"),
        ("time.sleep(30)", "no answer within 0.5 s"),
        # 100 MB, cut at 1 MiB
        (
            "for _ in range(1600): sys.stdout.write('x' * 65536)",
            "printed more than 1,048,576 bytes",
        ),
        ("os.kill(os.getpid(), 9)", "killed by SIGKILL"),
        # waits for a person on its stdin: it gets end-of-input at once, not a hang
        ("input('really? '); print('{}')", "exited with code 1"),
    ],
)
def test_a_failed_acquisition_aborts_under_yes_and_is_logged(tmp_path, body, problem):
    timeout = 0.5 if "sleep" in body else 10
    rig = session(tmp_path, acquire={"command": [daq(tmp_path, body)], "timeout_s": timeout})
    outcome = rig.run(AutoOperator(simulator=True))
    assert outcome.aborted and problem in outcome.reason
    # Who aborted and where the rig was left (issue 23 item 2).
    assert outcome.reason.startswith("acquisition 1 at R1 point 1: ")
    assert "; aborted by --yes (nothing is retried without a person); the rig stayed at x " in (
        outcome.reason
    )
    _raw, _started, done, points = log_of(rig)
    assert points == [(1, 1, "aborted")]  # the decision is not lost
    assert len(done) == 1 and done[0]["ok"] is False and problem in done[0]["problem"]
    assert read_log(rig.log_path).decode("/cts/command")[-1]["index"] == 1  # nothing moved on


def test_retry_then_skip_after_failures(tmp_path):
    # fails the first time at each point, answers after
    body = "if count(f'n{req[\"index\"]}') == 1: sys.exit(2)\n" + loads_body()
    rig = session(tmp_path, acquire={"command": [daq(tmp_path, body)], "timeout_s": 10})
    operator = ScriptedOperator(step_failures=["retry", "skip"])
    outcome = rig.run(operator)
    assert outcome.accepted == 1 and outcome.skipped == 1
    raw, _started, done, points = log_of(rig)
    assert points == [(1, 1, "accepted"), (2, 1, "skipped")]
    assert [(a["index"], a["acquisition"], a["retry_of"], a["ok"]) for a in done] == [
        (1, 1, None, False),
        (1, 2, 1, True),
        (2, 1, None, False),
    ]
    assert sum("ACQUISITION FAILED: exited with code 2" in q for q in operator.asked) == 2
    skipped = raw.decode("/cts/point")[1]
    assert skipped["reason"] == "acquisition 1 at R1 point 2: exited with code 2; skipped by script"
    assert skipped["measured"] is None  # a skip has no measurement and no verdict (issue 13)
    # cts analyze lists both failures (the log here has no header: read its acquisitions)
    from campaign.analysis.acquisition import acquisitions_frame, failed_acquisitions

    frame = acquisitions_frame([raw], 0)
    failed = [(f.index, f.acquisition, f.problem) for f in failed_acquisitions(frame)]
    assert failed == [(1, 1, "exited with code 2"), (2, 1, "exited with code 2")]
    assert frame["value_index"].tolist()[1] == 1.0 and math.isnan(frame["value_index"][0])


def test_accepted_only_acquires_once_the_operator_accepts(tmp_path):
    acquire = {"command": [daq(tmp_path, loads_body())], "when": "accepted-only"}
    rig = session(tmp_path, acquire=acquire)
    rig.run(ScriptedOperator(reviews=["r", "a", "a"]))
    _raw, _started, done, points = log_of(rig)
    assert points == [(1, 1, "repeated"), (1, 2, "accepted"), (2, 1, "accepted")]
    assert [(a["index"], a["attempt"], a["when"]) for a in done] == [
        (1, 2, "accepted-only"),
        (2, 1, "accepted-only"),
    ]


def test_ctrl_c_during_an_acquisition_stops_the_daq_and_asks(tmp_path):
    body = (
        "if req['index'] == 1:\n    open('pid', 'w').write(str(os.getpid())); time.sleep(30)\n"
        + loads_body()
    )
    rig = session(tmp_path, acquire={"command": [daq(tmp_path, body)], "timeout_s": 60})

    def interrupt_once_started():
        deadline = time.monotonic() + 60  # generous: the first point comes late when loaded
        while not (tmp_path / "pid").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_once_started, daemon=True).start()
    operator = ScriptedOperator(step_failures=["skip"])
    t0 = time.monotonic()
    outcome = rig.run(operator)
    assert time.monotonic() - t0 < 20
    raw, _started, done, points = log_of(rig)
    assert done[0]["interrupted"] is True and "Ctrl-C" in done[0]["problem"]
    assert points[0] == (1, 1, "skipped")
    assert any(
        e["kind"] == "interrupt" and "DAQ was stopped" in e["message"]
        for e in raw.decode("/cts/event")
    )
    pid = int((tmp_path / "pid").read_text())
    with pytest.raises(ProcessLookupError):
        for _ in range(100):
            os.kill(pid, 0)
            if "zombie" in Path(f"/proc/{pid}/status").read_text():
                raise ProcessLookupError
            time.sleep(0.02)
    assert outcome.skipped == 1 and outcome.accepted == 1 and not outcome.aborted
    assert any("ACQUISITION FAILED: interrupted by Ctrl-C" in q for q in operator.asked)


CONDITIONS_BODY = (
    "n = count('reads')\n"
    "off = 0.02 if n == 1 else 0.001\n"
    "print(json.dumps({'values': {'mach': req['mach'] + off, 'pressure_bar': "
    "req['pressure_bar'], 'total_temperature_K': 290.0}}))"
)


def test_conditions_out_of_tolerance_wait_and_read_again(tmp_path):
    rig = session(
        tmp_path,
        conditions={"command": [daq(tmp_path, CONDITIONS_BODY)]},
        tolerance={"mach": 0.005},
    )
    operator = ScriptedOperator(conditions=["wait"])
    outcome = rig.run(operator)
    assert outcome.accepted == 2
    raw = read_log(rig.log_path)
    measured = [c for c in raw.decode("/cts/conditions") if c.get("kind") == "measured"]
    assert [(c["index"], c["reading"], c["in_tolerance"]) for c in measured] == [
        (1, 1, False),
        (1, 2, True),
        (2, 1, True),
    ]
    assert measured[0]["measured_mach"] == pytest.approx(0.82)
    assert measured[0]["values"]["total_temperature_K"] == 290.0
    assert measured[0]["mach"] == 0.8 and measured[0]["tolerance_mach"] == 0.005
    # Which quantity, by how much, against which tolerance (issue 23 item 9).
    assert operator.asked[-1] == (
        "OUT OF TOLERANCE: Mach 0.8200 (requested 0.8): off by +0.02, beyond the tolerance ±0.005"
    )
    acknowledged = [c for c in raw.decode("/cts/conditions") if "kind" not in c]
    assert [(c["run"], c["mach"]) for c in acknowledged] == [("R1", 0.8)]  # as before


def test_conditions_out_of_tolerance_abort_under_yes(tmp_path):
    rig = session(tmp_path, conditions={"command": [daq(tmp_path, CONDITIONS_BODY)]})
    outcome = rig.run(AutoOperator(simulator=True))
    assert outcome.aborted and "OUT OF TOLERANCE: Mach 0.82" in outcome.reason
    assert log_of(rig)[3] == [(1, 1, "aborted")]


def test_tcp_steps_served_by_cts(tmp_path):
    server, where = serve_tcp()
    try:
        rig = session(tmp_path, acquire={"tcp": where}, conditions={"tcp": where})
        outcome = rig.run(AutoOperator(simulator=True))
    finally:
        server.shutdown()
        server.server_close()
    assert outcome.accepted == 2
    raw, _started, done, _points = log_of(rig)
    assert [a["daq"] for a in done] == [where, where]
    assert (
        done[1]["reply"]["values"]["normal_force_N"] != done[0]["reply"]["values"]["normal_force_N"]
    )
    measured = [c for c in raw.decode("/cts/conditions") if c.get("kind") == "measured"]
    assert [c["measured_mach"] for c in measured] == [0.8012, 0.8012]


def test_validate_refuses_a_missing_program_with_file_line(tmp_path, capsys):
    path = tmp_path / "m.yaml"
    path.write_text(MATRIX.format(steps="  acquire: {command: [./no-daq.py]}"))
    with pytest.raises(SystemExit) as info:
        main(["validate", str(path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"{path}:4:23: defaults.acquire.command: no executable program './no-daq.py'" in err


def cts(*args, cwd, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "campaign", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_kill_9_during_an_acquisition_then_resume_acquires_it_once_more(tmp_path):
    # point 2's first acquisition hangs (the session is killed during it); afterwards it answers
    body = (
        "if req['index'] == 2 and count('hang') == 1:\n"
        "    open('hanging', 'w').write(str(os.getpid())); time.sleep(60)\n" + loads_body()
    )
    matrix = tmp_path / "matrix.yaml"
    matrix.write_text(MATRIX.format(steps=f"  acquire: {{command: [{daq(tmp_path, body)}]}}"))
    first = cts("run", str(matrix), "--driver", "sim:inf", "--yes", "--log", "a.mcap", cwd=tmp_path)
    deadline = time.monotonic() + 60
    hanging = tmp_path / "hanging"
    while not (hanging.exists() and hanging.read_text()) and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(first.pid, signal.SIGKILL)
    first.communicate(timeout=30)
    # The DAQ outlives a kill -9 of cts (docs/acquisition.md): the test stops it itself.
    os.kill(int(hanging.read_text()), signal.SIGKILL)
    killed = read_log(tmp_path / "a.mcap")
    assert not killed.complete
    second = cts(
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--resume",
        "a.mcap",
        "--log",
        "b.mcap",
        cwd=tmp_path,
    )
    out, err = second.communicate(timeout=120)
    assert second.returncode == 0, err
    assert "DAQ acquisition 2 (again: the session before stopped during it)" in out
    a = [x for x in killed.decode("/cts/acquisition") if x["phase"] == "started"]
    resumed = read_log(tmp_path / "b.mcap")
    b = resumed.decode("/cts/acquisition")
    assert [(x["index"], x["acquisition"]) for x in a] == [(1, 1), (2, 1)]
    assert [
        (x["phase"], x["index"], x["attempt"], x["acquisition"], x["retry_of"], x["resumed"])
        for x in b
    ] == [("started", 2, 1, 2, 1, True), ("done", 2, 1, 2, 1, True)]
    assert [(p["index"], p["decision"]) for p in resumed.decode("/cts/point")] == [(2, "accepted")]
    from campaign.analysis import load, points_table

    table = points_table(load([tmp_path / "a.mcap", tmp_path / "b.mcap"]))
    assert table[["session", "index", "acquisition_status"]].values.tolist() == [
        [0, 1, "ok"],
        [1, 2, "ok"],
    ]


def example_copy(tmp_path):
    text = (REPO / "examples/acquisition.yaml").read_text()
    (tmp_path / "acquisition.yaml").write_text(text.replace("python3", f"{sys.executable}, -S"))
    (tmp_path / "sim_daq.py").write_text((REPO / "examples/sim_daq.py").read_text())
    return tmp_path / "acquisition.yaml"


def test_the_example_end_to_end_under_yes_then_analyzed(tmp_path, capsys):
    from campaign.analysis import load, points_table, summarize
    from campaign.analysis.plots import plot_acquisition

    matrix = example_copy(tmp_path)
    log = tmp_path / "acq.mcap"
    with pytest.raises(SystemExit) as info:
        main(["run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)])
    out, err = capsys.readouterr()
    assert info.value.code in (0, None), err
    assert "7 accepted" in out
    assert (
        "Tunnel conditions in tolerance: Mach 0.8012 (requested 0.8): off by +0.0012, within "
        "±0.005; pressure 0.9969 bar (requested 1 bar): off by -0.0031 bar, within ±0.01 bar"
    ) in out
    raw = read_log(log)
    assert not raw.damaged
    done = [a for a in raw.decode("/cts/acquisition") if a["phase"] == "done"]
    assert len(done) == 7 and all(a["ok"] for a in done)
    (record,) = done[0]["files"]
    data = raw.attachments[record["attachment"]]
    assert len(data) == record["size"] and data.startswith(b"tap,cp\n")
    assert (tmp_path / record["path"]).read_bytes() == data
    # cts analyze: the values and the measured conditions in the points table, and the plot
    campaign = load([log])
    summary = summarize(campaign)
    assert summary.acquisitions == 7 and summary.failed_acquisitions == []
    table = points_table(campaign)
    assert len(table) == 7 and (table["acquisition_status"] == "ok").all()
    by_request = {(a["run"], a["index"]): a["reply"]["values"] for a in done}
    for row in table.itertuples():
        values = by_request[(row.run, row.index)]
        assert row.value_normal_force_N == values["normal_force_N"]
        assert row.value_pitching_moment_Nm == values["pitching_moment_Nm"]
    assert (table["conditions_mach"] == 0.8012).all()
    assert (table["conditions_pressure_bar"] == 0.9969).all()
    alpha_sweep = table[table["run"] == "A02"].sort_values("commanded_alpha_deg")
    assert alpha_sweep["value_normal_force_N"].is_monotonic_increasing  # the lift slope
    png = plot_acquisition(table, tmp_path / "acquisition.png", "example")
    assert png.stat().st_size > 10_000


def test_the_terminal_asks_after_a_failed_step_and_out_of_tolerance_conditions():
    import io

    from campaign.runner.operator import ConditionsChoice, Recovery, TerminalOperator

    def answers(text):
        out = io.StringIO()
        return TerminalOperator("me", io.StringIO(text), out), out

    op, out = answers("x\nr\n")
    assert op.step_failed("ACQUISITION FAILED: exited with code 3") is Recovery.RETRY
    assert out.getvalue().count("[r]un it again, [s]kip the point, or a[b]ort?") == 2
    assert answers("s\n")[0].step_failed("") is Recovery.SKIP
    assert answers("")[0].step_failed("") is Recovery.ABORT  # nobody there: abort
    for text, choice in (
        ("\n", ConditionsChoice.WAIT),
        ("a\n", ConditionsChoice.ACCEPT),
        ("s\n", ConditionsChoice.SKIP),
        ("b\n", ConditionsChoice.ABORT),
        ("", ConditionsChoice.ABORT),
    ):
        assert answers(text)[0].conditions_out("OUT OF TOLERANCE") is choice


@pytest.mark.parametrize(
    "steps, message",
    [
        ("  acquire: {command: [echo], tcp: 'h:1'}", "4:12: defaults.acquire: give exactly one"),
        ("  acquire: {}", "4:12: defaults.acquire: give exactly one"),
        ("  acquire: {tcp: 'daq:70000'}", "port of 'daq:70000' is not 1 to 65535"),
        (
            "  acquire: {tcp: 'no port'}",
            "4:12: defaults.acquire: tcp: expected HOST:PORT (e.g. daq-host:7600), got 'no port'",
        ),
        ("  acquire: {command: [echo], timeout_s: 0}", "defaults.acquire.timeout_s: Input should"),
        ("  acquire: {command: [echo], when: always}", "defaults.acquire.when: Input should be"),
        ("  acquire: {command: [echo], atach: true}", "unknown key 'atach'; did you mean 'attach'"),
        (
            "  conditions: {command: [/no/such/daq]}",
            "4:26: defaults.conditions.command: no executable program '/no/such/daq'",
        ),
        ("  conditions_tolerance: {mach: -1}", "defaults.conditions_tolerance.mach: Input should"),
    ],
)
def test_a_wrong_step_is_refused_where_it_is_written(tmp_path, steps, message):
    from schemas.expand import load_matrix
    from schemas.source import SourceError

    path = tmp_path / "m.yaml"
    path.write_text(MATRIX.format(steps=steps))
    with pytest.raises(SourceError) as info:
        load_matrix(path)
    assert message in str(info.value)
    assert str(info.value).startswith(f"{path}:4:")


def test_steps_are_inherited_and_the_innermost_wins(tmp_path):
    from schemas.expand import load_matrix

    text = MATRIX.format(
        steps="  acquire: {command: [echo, a]}\n  conditions_tolerance: {mach: 0.02}"
    )
    text = text.replace(
        "      - {x_mm: 20, y_mm: -10, alpha_deg: 1}",
        "      - {x_mm: 20, y_mm: -10, alpha_deg: 1, acquire: {tcp: 'h:9'},"
        " conditions_tolerance: {pressure_bar: 0.5}}",
    )
    path = tmp_path / "m.yaml"
    path.write_text(text)
    first, second = load_matrix(path).points
    assert first.steps.acquire.command == ("echo", "a") and first.steps.conditions is None
    assert (first.steps.tolerance_mach, first.steps.tolerance_pressure_bar) == (0.02, 0.01)
    assert second.steps.acquire.tcp == "h:9" and not second.steps.acquire.command
    assert (second.steps.tolerance_mach, second.steps.tolerance_pressure_bar) == (0.02, 0.5)
    assert first.steps.acquire.folder == tmp_path


def test_the_closing_line_and_the_analysis_count_failed_acquisitions_and_waived_conditions(
    tmp_path,
):
    """Issue 23 item 10: two failed acquisitions (each run again) and conditions accepted out
    of tolerance are in the session's closing line and in cts analyze's counts."""
    from campaign.analysis import load, summarize
    from campaign.analysis.tables import counts_table
    from campaign.runner.ledger import counts_line

    body = "if count(f'n{req[\"index\"]}') == 1: sys.exit(2)\n" + loads_body()
    rig = session(
        tmp_path,
        acquire={"command": [daq(tmp_path, body)], "timeout_s": 10},
        conditions={"command": [daq(tmp_path, CONDITIONS_BODY, "conditions.py")]},
        tolerance={"mach": 0.005},
    )
    operator = ScriptedOperator(step_failures=["retry", "retry"], conditions=["accept"])
    outcome = rig.run(operator)
    assert outcome.accepted == 2 and not outcome.aborted
    assert (outcome.step_failed, outcome.step_waived) == (
        {"conditions": 0, "acquire": 2},
        {"conditions": 1, "acquire": 0},
    )
    assert counts_line(outcome) == (
        "2 accepted (0 out of tolerance), 0 skipped, 0 repeated, 0 retried, "
        "0 failed conditions readings, 1 accepted with the tunnel conditions out of tolerance, "
        "2 failed acquisitions"
    )
    summary = summarize(load([rig.log_path], plan=False))
    assert summary.counts.accepted_conditions_out == 1
    assert len(summary.failed_acquisitions) == 2
    rows = dict(counts_table(summary).rows)
    assert rows["failed acquisitions"] == "2"
    assert rows["accepted at conditions out of tolerance"] == "1"


LIMITED = {"normal_force_N": {"min": -50, "max": 80}}


def limited_session(tmp_path, limits, alpha_force=100):
    body = (
        "print(json.dumps({'values': {'normal_force_N': "
        f"{alpha_force} * req['commanded']['alpha_deg'], 'index': req['index']}}}}))"
    )
    return session(
        tmp_path,
        acquire={"command": [daq(tmp_path, body)], "timeout_s": 10, "limits": limits},
    )


def test_a_value_outside_its_limit_is_a_failed_point_the_operator_decides_on(tmp_path):
    """Issue 23 item 11: R1 point 2 (alpha 1) reads 100 N, above its limit 80: a failed
    acquisition, logged with its limit, asked about (skip), in the analysis."""
    from campaign.analysis import load, points_table, summarize

    rig = limited_session(tmp_path, LIMITED)
    operator = ScriptedOperator(step_failures=["skip"])
    outcome = rig.run(operator)
    assert (outcome.accepted, outcome.skipped, outcome.aborted) == (1, 1, False)
    raw, _started, done, points = log_of(rig)
    assert points == [(1, 1, "accepted"), (2, 1, "skipped")]
    assert [a["ok"] for a in done] == [True, False]
    assert done[1]["limits"] == [
        {
            "name": "normal_force_N",
            "value": 100.0,
            "min": -50,
            "max": 80,
            "stop": False,
            "ok": False,
        }
    ]
    problem = "outside its limits: normal_force_N 100 above its maximum 80"
    assert done[1]["problem"] == problem and done[0]["limits"][0]["ok"] is True
    assert operator.asked[-1] == f"ACQUISITION FAILED: {problem}"
    assert raw.decode("/cts/point")[1]["reason"] == (
        f"acquisition 1 at R1 point 2: {problem}; skipped by script"
    )
    data = load([rig.log_path], plan=False)
    table = points_table(data)
    assert table["acquisition_out_of_limits"].tolist() == ["", "normal_force_N 100 > max 80"]
    (failed,) = summarize(data).failed_acquisitions
    assert (failed.index, failed.problem) == (2, problem)


def test_a_limit_with_stop_holds_the_rig_and_under_yes_aborts_at_once(tmp_path):
    """`stop: true` (a balance overload): the campaign stops at once with the rig held
    (nothing moves after it, no step runs again), logged; under --yes it aborts."""
    rig = limited_session(tmp_path, {"normal_force_N": {"max": 80, "stop": True}})
    outcome = rig.run(AutoOperator(simulator=True))
    assert outcome.aborted and outcome.accepted == 1
    assert outcome.reason.startswith(
        "acquisition 1 at R1 point 2: outside its limits: normal_force_N 100 above its maximum "
        "80 (stop); aborted by --yes (nothing is retried without a person); the rig stayed at x "
    )
    raw, _started, done, points = log_of(rig)
    assert points == [(1, 1, "accepted"), (2, 1, "aborted")]
    assert len(done) == 2  # the DAQ was not run again
    limit = [e for e in raw.decode("/cts/event") if e["kind"] == "limit"]
    assert len(limit) == 1 and limit[0]["level"] == "error"
    assert "the campaign is stopped, the rig held" in limit[0]["message"]
    commands = raw.decode("/cts/command")
    assert commands[-1]["index"] == 2 and commands[-1]["purpose"] == "point"  # no park


def test_a_held_campaign_goes_on_only_on_the_operators_word(tmp_path):
    rig = limited_session(tmp_path, {"normal_force_N": {"max": 80, "stop": True}})
    operator = ScriptedOperator(holds=["skip"])
    outcome = rig.run(operator)
    assert (outcome.accepted, outcome.skipped, outcome.aborted) == (1, 1, False)
    assert operator.asked[-1].startswith("LIMIT EXCEEDED: acquisition 1 at R1 point 2: ")
    assert read_log(rig.log_path).decode("/cts/point")[1]["reason"].endswith("; skipped by script")


def test_limits_are_checked_where_they_are_written(tmp_path):
    from schemas.expand import load_matrix
    from schemas.source import SourceError

    for limit, message in (
        ({"min": 5, "max": 1}, "min (5) must not exceed max (1)"),
        ({"stop": True}, "give min, max or both"),
        ({"max": "80"}, "max"),
    ):
        path = tmp_path / "m.yaml"
        steps = f"  acquire: {json.dumps({'tcp': 'h:1', 'limits': {'f': limit}})}"
        path.write_text(MATRIX.format(steps=steps))
        with pytest.raises(SourceError) as info:
            load_matrix(path)
        text = str(info.value)
        assert "m.yaml:4:" in text and message in text, text


def test_a_limit_says_its_range_in_words_and_a_missing_value_breaks_it():
    """A limit on a value the reply lacks (a misspelt name) fails rather than passing
    unseen, and the line says the range as a person reads it (it said `[, 5]`)."""
    from schemas.steps import ValueLimit

    assert ValueLimit(max=5).problem("normal_N", None) == (
        "normal_N: not in the reply (limited to at most 5)"
    )
    assert ValueLimit(min=-2).problem("f", None) == "f: not in the reply (limited to at least -2)"
    assert ValueLimit(min=-2, max=3).problem("f", None).endswith("(limited to -2 to 3)")
    assert ValueLimit(min=-2, max=3).problem("f", 4.5) == "f 4.5 above its maximum 3"
    assert ValueLimit(min=-2, max=3).problem("f", 3.0) == ""


def test_the_daq_shows_a_live_line_with_its_time_against_the_timeout(tmp_path):
    """Issue 23 item 8: while the DAQ runs, a live line names the step and its program and
    counts its time against the timeout."""
    import io

    from rich.console import Console

    from campaign.runner.display import ConsoleDisplay

    body = "if req['index'] == 1: time.sleep(1.2)\n" + loads_body()
    rig = session(tmp_path, acquire={"command": [daq(tmp_path, body)], "timeout_s": 20})
    screen = io.StringIO()
    display = ConsoleDisplay(Console(file=screen, force_terminal=True, width=200), rig.inputs.rig)
    outcome = rig.run(AutoOperator(simulator=True), display)
    display.close()
    assert outcome.accepted == 2
    shown = screen.getvalue()
    lines = set(
        re.findall(r"acquire \(\./daq\.py\): running, ([\d.]+) s of its 20 s timeout", shown)
    )
    assert lines, shown[-2000:]
    assert max(float(t) for t in lines) >= 0.5  # it counts while the DAQ runs


def test_analyze_rebuilds_the_plan_when_the_daq_is_a_program_beside_the_matrix(tmp_path, capsys):
    # The log carries the matrix, not the DAQ's program: analysis needs the matrix only, so
    # a program the scratch folder lacks must not stop the plan from being rebuilt.
    from campaign.analysis import load, points_table

    steps = f"  acquire: {json.dumps({'command': [daq(tmp_path, loads_body())]})}"
    matrix = tmp_path / "m.yaml"
    matrix.write_text(MATRIX.format(steps=steps))
    log = tmp_path / "run.mcap"
    with pytest.raises(SystemExit) as info:
        main(["run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)])
    assert info.value.code in (0, None), capsys.readouterr().err
    data = load([log])
    assert data.plan is not None, data.context.note
    table = points_table(data)
    assert list(table["tolerance_position_mm"]) == [0.05, 0.05]
    assert table["planned_move_s"].notna().all() and (table["planned_move_s"] > 0).all()

"""One step of the tunnel's side run as cts runs it: a program or a TCP service, and every
way it can go wrong (timeout, exit code, garbage, too much output, a hang, a kill, Ctrl-C)."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from campaign.daq.sim import serve_tcp, simulated_reply
from campaign.daq.step import MAX_OUTPUT_BYTES, environment, parse_reply, run_step
from schemas.expand import Origin, StepSpec, resolve_program

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
REQUEST = {
    "step": "acquire",
    "campaign": "c",
    "run": "R1",
    "index": 3,
    "repeat": 1,
    "point": 3,
    "attempt": 2,
    "acquisition": 1,
    "mach": 0.8,
    "pressure_bar": 1.0,
    "theta_deg": 0.0,
    "commanded": {
        "x_mm": 10.0,
        "y_mm": -5.0,
        "alpha_deg": 0.5,
        "dx_mm": 1.0,
        "dyf_mm": 2.0,
        "dym_mm": 3.0,
    },
    "measured": {
        "x_mm": 10.01,
        "y_mm": -5.0,
        "alpha_deg": 0.5,
        "dx_mm": 1.0,
        "dyf_mm": 2.0,
        "dym_mm": 3.0,
    },
}


def spec(folder, command=(), tcp="", timeout_s=5.0, attach=False):
    return StepSpec(
        "acquire",
        tuple(command),
        tcp,
        timeout_s,
        "every-attempt",
        attach,
        Path(folder),
        Origin("m.yaml", 1, 1),
    )


def script(folder, body, name="daq.py"):
    path = Path(folder) / name
    path.write_text(f"#!{sys.executable} -S\nimport sys, json, os, time\n{body}\n")
    path.chmod(0o755)
    return f"./{name}"


def test_a_program_gets_the_point_on_stdin_and_in_a_clean_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("SECRET_TOKEN", "x")
    prog = script(
        tmp_path,
        """
req = json.load(sys.stdin)
env = {k: v for k, v in os.environ.items() if k.startswith(("CTS_", "SECRET"))}
open("out.bin", "wb").write(b"scanner data")
print(json.dumps({"values": {"n": req["index"] * 1.5, "cwd_ok": float(os.getcwd() == sys.argv[1])},
                  "files": ["out.bin"], "message": json.dumps(env)}))
""",
    )
    out = run_step(spec(tmp_path, [prog, str(tmp_path)], attach=True), REQUEST)
    assert out.ok, out.problem
    assert out.exit_code == 0 and out.reply.status == "ok"
    assert out.reply.values == {"n": 4.5, "cwd_ok": 1.0}
    env = json.loads(out.reply.message)
    assert "SECRET_TOKEN" not in env
    assert env["CTS_RUN"] == "R1" and env["CTS_INDEX"] == "3" and env["CTS_ATTEMPT"] == "2"
    assert env["CTS_MACH"] == "0.8" and env["CTS_PRESSURE_BAR"] == "1.0"
    assert env["CTS_MEASURED_X_MM"] == "10.01" and env["CTS_COMMANDED_DYM_MM"] == "3.0"
    (record,) = out.files
    assert record.size == 12 and record.data == b"scanner data"
    assert record.sha256 == hashlib.sha256(b"scanner data").hexdigest()


@pytest.mark.parametrize(
    "body, problem",
    [
        ("time.sleep(30)", "no answer within 0.5 s: stopped"),
        ("sys.stdin.read(); sys.exit(3)", "exited with code 3"),
        ("print('garbage {')", "malformed reply: not one JSON object"),
        ("print('[1, 2]')", "malformed reply: a JSON list, not an object"),
        ("print(json.dumps({'values': {'a': 'x'}}))", "malformed reply: values.a is not a number"),
        (
            "print(json.dumps({'status': 'error', 'message': 'scanner 2 offline'}))",
            "the DAQ reported an error: scanner 2 offline",
        ),
        ("print(json.dumps({'files': ['missing.dat']}))", "file missing.dat: no such file"),
        ("os.kill(os.getpid(), 9)", "killed by SIGKILL"),
        # 100 MB, cut at 1 MiB
        (
            "for _ in range(1600): sys.stdout.write('x' * 65536)",
            "printed more than 1,048,576 bytes",
        ),
        # reads its stdin forever: it gets end-of-file at once, so it answers
        ("sys.stdin.read(); print('{}')", ""),
        # never reads its stdin and never ends: the timeout
        ("time.sleep(30)\nsys.stdin.read()", "no answer within 0.5 s"),
    ],
)
def test_every_failure_is_an_outcome_not_an_exception(tmp_path, body, problem):
    timeout = 0.5 if "sleep" in body else 10.0
    t0 = time.monotonic()
    out = run_step(spec(tmp_path, [script(tmp_path, body)], timeout_s=timeout), REQUEST)
    assert time.monotonic() - t0 < 5.0
    assert out.ok is (problem == "")
    assert out.problem.startswith(problem)
    assert out.output_bytes <= MAX_OUTPUT_BYTES + 65536
    if "0.5 s" in problem:
        assert out.timed_out and out.exit_code == -signal.SIGKILL


def test_a_timed_out_program_is_killed_with_its_children(tmp_path):
    prog = script(
        tmp_path,
        """
import subprocess
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
open("child.pid", "w").write(str(child.pid))
time.sleep(30)
""",
    )
    out = run_step(spec(tmp_path, [prog], timeout_s=1.0), REQUEST)
    assert out.timed_out
    pid = int((tmp_path / "child.pid").read_text())
    for _ in range(100):  # killed at once; reaped (or a zombie, where init does not reap)
        try:
            if "zombie" in Path(f"/proc/{pid}/status").read_text():
                break
        except FileNotFoundError:
            break
        time.sleep(0.02)
    else:
        pytest.fail("the DAQ's child survived the kill")


def test_stderr_keeps_its_tail(tmp_path):
    prog = script(tmp_path, "sys.stderr.write('x' * 10000 + 'THE END'); print('{}')")
    out = run_step(spec(tmp_path, [prog]), REQUEST)
    assert out.ok and out.stderr_tail.endswith("THE END") and len(out.stderr_tail) == 4096


def test_ctrl_c_stops_the_program(tmp_path):
    prog = script(tmp_path, "open('started', 'w').close()\ntime.sleep(30)")

    def interrupt_once_started():
        # Ctrl-C once the program runs (not after a fixed delay, which on a loaded machine
        # can come before cts has even started it).
        deadline = time.monotonic() + 60
        while not (tmp_path / "started").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_once_started, daemon=True).start()
    t0 = time.monotonic()
    out = run_step(spec(tmp_path, [prog], timeout_s=20), REQUEST)
    assert time.monotonic() - t0 < 3
    assert out.interrupted and not out.ok and "Ctrl-C" in out.problem
    assert out.exit_code == -signal.SIGKILL


def test_tcp_one_line_each_way(tmp_path):
    server, where = serve_tcp()
    try:
        out = run_step(spec(tmp_path, tcp=where), REQUEST)
        assert out.ok, out.problem
        assert out.reply.values == simulated_reply(REQUEST)["values"]
        assert out.reply.values["normal_force_N"] != 0
    finally:
        server.shutdown()
        server.server_close()


def test_tcp_failures(tmp_path):
    server, where = serve_tcp(delay_s=1.0)
    try:
        slow = run_step(spec(tmp_path, tcp=where, timeout_s=0.3), REQUEST)
        assert not slow.ok and slow.timed_out and "no answer within 0.3 s" in slow.problem
    finally:
        server.shutdown()
        server.server_close()
    refused = run_step(spec(tmp_path, tcp=where, timeout_s=0.5), REQUEST)
    assert not refused.ok and "ConnectionRefusedError" in refused.connection_error


def test_the_example_daq_and_cts_serve_the_same_loads(tmp_path):
    out = run_step(spec(EXAMPLES, [sys.executable, "sim_daq.py"]), REQUEST)
    assert out.ok, out.problem
    assert out.reply.values == simulated_reply(REQUEST)["values"]
    cond = run_step(
        spec(EXAMPLES, [sys.executable, "sim_daq.py"]), {**REQUEST, "step": "conditions"}
    )
    assert cond.reply.values == simulated_reply({**REQUEST, "step": "conditions"})["values"]


def test_the_loads_vary_with_the_pose():
    def normal(y, alpha):
        pose = {**REQUEST["measured"], "y_mm": y, "alpha_deg": alpha}
        return simulated_reply({**REQUEST, "measured": pose})["values"]["normal_force_N"]

    assert normal(-5, 2) > normal(-5, 0)  # lift slope
    assert normal(-60, 0) > normal(-5, 0)  # the parent's interference fades below it


def test_a_program_next_to_a_matrix_named_relatively_is_found(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    prog = script(tmp_path, "print(json.dumps({'message': sys.stdin.read()[:1]}))")
    assert resolve_program(prog, Path(".")) == str(tmp_path / "daq.py")
    out = run_step(spec(Path("."), [prog]), REQUEST)  # not looked up on PATH
    assert out.ok and out.reply.message == "{"


def test_parse_reply_refuses_nan_and_accepts_the_minimum():
    assert parse_reply(b"{}")[0].status == "ok"
    assert parse_reply(b'{"values": {"a": NaN}}')[0] is None
    assert parse_reply(b"\xff")[1] == "not UTF-8"
    assert environment({"run": "R", "measured": None})["CTS_RUN"] == "R"


def test_cts_serves_the_simulated_daq_over_tcp(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "campaign", "daq-sim", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        where = line.split("listening on ")[1].split()[0]
        out = run_step(spec(tmp_path, tcp=where), REQUEST)
        assert out.ok, (out.problem, line)
        assert out.reply.values == simulated_reply(REQUEST)["values"]
    finally:
        proc.terminate()
        proc.communicate(timeout=10)

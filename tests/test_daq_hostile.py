"""A hostile DAQ never loses a decision, reads a file outside its folder, or outlives its
acquisition (issue 26, items 1, 12 and 14).

The reply decoder may only ever return a reply or a failed acquisition (hypothesis drives
it and the whole TCP exchange); the files a reply names are confined to the matrix's folder
with links resolved, hashed while streamed, within the step's timeout, attached within a
total; every process the program started is killed when it is done, even a `setsid` one.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import socketserver
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_acquisition import MATRIX as ACQUIRING
from test_acquisition import session as acquiring
from test_daq_step import spec

from campaign.daq.step import MAX_ATTACH_TOTAL_BYTES, Reply, StepOutcome, parse_reply, run_step
from campaign.log.reader import read_log
from campaign.runner.operator import AutoOperator
from schemas.expand import Origin, StepSpec

ROOT = Path(__file__).resolve().parent.parent
REQUEST = {"step": "acquire", "campaign": "c", "run": "R1", "index": 1, "attempt": 1}


class Replies(socketserver.ThreadingTCPServer):
    """A TCP DAQ that answers each connection with the next reply given (bytes, sent as
    they are, then the connection closes)."""

    allow_reuse_address = True
    daemon_threads = True

    def __init__(self) -> None:
        self.replies: list[bytes] = []
        outer = self

        class Handler(socketserver.StreamRequestHandler):
            def handle(self) -> None:
                self.rfile.readline()
                self.wfile.write(outer.replies.pop(0) if outer.replies else b"{}\n")

        super().__init__(("127.0.0.1", 0), Handler)
        threading.Thread(target=self.serve_forever, daemon=True).start()

    @property
    def where(self) -> str:
        return f"127.0.0.1:{self.server_address[1]}"


@pytest.fixture
def daq():
    server = Replies()
    yield server
    server.shutdown()
    server.server_close()


# --- the decoder: a reply, or what is wrong with it, for any bytes -------------------------

JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**500), max_value=10**500)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(alphabet=st.characters(codec=None, exclude_categories=()), max_size=20),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)
REPLIES = st.fixed_dictionaries(
    {},
    optional={
        "status": JSON | st.sampled_from(["ok", "error"]),
        "values": JSON | st.dictionaries(st.text(max_size=120), JSON, max_size=5),
        "files": JSON | st.lists(st.text(max_size=30), max_size=3),
        "message": JSON | st.text(max_size=50),
    },
)


def _encoded(obj: object) -> bytes:
    try:
        return json.dumps(obj).encode("utf-8", errors="surrogatepass")
    except ValueError:  # an integer too long for Python's own str()
        return b"{}"


def _checked(result: tuple[Reply | None, str]) -> None:
    reply, problem = result
    assert (reply is None) != (problem == "")
    if reply is not None:
        assert reply.status in ("ok", "error")
        json.dumps(reply.as_json(), allow_nan=False).encode("utf-8")  # loggable, printable
        assert "\n" not in reply.message and all(v == v for v in reply.values.values())


@settings(max_examples=400, deadline=None)
@given(data=st.binary(max_size=300) | REPLIES.map(_encoded))
def test_the_decoder_returns_a_reply_or_a_problem_for_any_bytes(data):
    _checked(parse_reply(data))


@settings(max_examples=200, deadline=None)
@given(depth=st.integers(1, 200_000), big=st.integers(300, 4000))
def test_the_decoder_takes_deep_nesting_and_huge_integers(depth, big):
    _checked(parse_reply(b'{"status": ' + b"[" * depth + b"]" * depth + b"}"))
    _checked(parse_reply(b'{"values": {"n": 1' + b"0" * big + b"}}"))


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=200) | REPLIES.map(_encoded))
def test_a_tcp_step_comes_back_as_an_outcome_for_any_reply(daq, tmp_path, data):
    daq.replies.append(data.replace(b"\n", b" ") + b"\n")
    out = run_step(spec(tmp_path, tcp=daq.where, timeout_s=5), REQUEST)
    assert isinstance(out, StepOutcome) and out.ok == (out.problem == "")
    assert out.ok or out.reply is None or out.problem


# --- the tester's triggers, in a campaign: a failed acquisition and a decision --------------


@pytest.mark.parametrize(
    ("reply", "problem"),
    [
        (b'{"files": ["a\\u0000b"]}\n', "files[0] is no path"),
        (b'{"values": {"n": 1' + b"0" * 400 + b"}}\n", "values.n must be a finite number"),
        (b'{"message": "\\ud800"}\n', "message is not valid Unicode"),
        (b'{"files": ["/etc/passwd"]}\n', "file /etc/passwd: outside"),
    ],
    ids=["nul-in-a-file", "400-digits", "lone-surrogate", "outside-the-folder"],
)
def test_a_hostile_reply_is_a_failed_acquisition_with_its_decision(tmp_path, daq, reply, problem):
    daq.replies.append(reply)
    rig = acquiring(tmp_path, acquire={"tcp": daq.where, "timeout_s": 5, "attach": True})
    outcome = rig.run(AutoOperator(simulator=True))
    assert outcome.aborted and problem in outcome.reason
    assert "; aborted by --yes (nothing is retried without a person)" in outcome.reason
    raw = read_log(rig.log_path)
    assert [p["decision"] for p in raw.decode("/cts/point")] == ["aborted"]
    assert raw.decode("/cts/event")[-1]["kind"] == "aborted"
    assert raw.metadata["cts.outcome"]["ended"] == "aborted"
    assert not [name for name in raw.attachments if name.startswith("daq/")]


def test_validate_refuses_a_nul_in_a_command(tmp_path):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(ACQUIRING.format(steps='  acquire: {command: [python3, "-c\\0pass"]}'))
    done = subprocess.run(
        [sys.executable, "-m", "campaign", "validate", str(matrix)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert (
        done.stderr.strip() == f"cts: {matrix}:4:32: text with a NUL character (\\0) in it: refused"
    )


def test_a_nul_in_a_program_argument_made_in_code_is_a_failed_step(tmp_path):
    out = run_step(spec(tmp_path, [sys.executable, "-c\0pass"]), REQUEST)
    assert not out.ok and "cannot start" in out.problem and "null" in out.problem


# --- the files a reply names ----------------------------------------------------------------


def _named(daq, tmp_path, files, attach=True, timeout_s=5.0) -> StepOutcome:
    daq.replies.append(json.dumps({"files": files}).encode() + b"\n")
    return run_step(spec(tmp_path, tcp=daq.where, attach=attach, timeout_s=timeout_s), REQUEST)


def test_a_file_outside_the_folder_or_through_a_link_out_is_refused(tmp_path, daq):
    outside = tmp_path / "secret"
    outside.write_text("the shadow file")
    folder = tmp_path / "matrix"
    folder.mkdir()
    (folder / "link").symlink_to(outside)
    (folder / "data.csv").write_text("1,2\n")
    os.mkfifo(folder / "fifo")
    for name in (str(outside), "../secret", "link", "/etc/passwd"):
        out = _named(daq, folder, [name])
        assert not out.ok and "outside" in out.problem and f"file {name}" in out.problem
        assert out.files[0].data is None and out.files[0].sha256 == ""
    fifo = _named(daq, folder, ["fifo"])  # would block a plain open()
    assert not fifo.ok and fifo.files[0].error == "not a regular file"
    good = _named(daq, folder, ["data.csv", str(folder / "data.csv")])
    assert good.ok and [f.data for f in good.files] == [b"1,2\n"] * 2


def test_files_in_names_the_folder_the_files_must_be_in(tmp_path, daq):
    from schemas.steps import Step

    out_dir = tmp_path / "daq-out"
    out_dir.mkdir()
    (out_dir / "a.bin").write_bytes(b"x")
    folder = tmp_path / "matrix"
    folder.mkdir()
    step = Step(tcp=daq.where, files_in="../daq-out")
    named = StepSpec(
        "acquire", (), daq.where, 5, "every-attempt", True, folder, Origin("m", 1, 1), step
    )
    daq.replies.append(json.dumps({"files": [str(out_dir / "a.bin"), "x.bin"]}).encode() + b"\n")
    out = run_step(named, REQUEST)
    assert out.files[0].data == b"x" and "outside" in out.files[1].error


def test_a_huge_sparse_file_is_hashed_within_the_timeout(tmp_path, daq):
    huge = tmp_path / "huge.bin"
    with open(huge, "wb") as f:
        f.truncate(200 << 30)  # 200 GB that the disk never stores
    t0 = time.monotonic()
    out = _named(daq, tmp_path, ["huge.bin"], attach=False, timeout_s=1.0)
    assert time.monotonic() - t0 < 10
    assert not out.ok and "not hashed within the step's timeout" in out.problem


ATTACH_COPIES = """
import json, resource, sys, threading
sys.path.insert(0, {tests!r})
from test_daq_hostile import Replies, spec, REQUEST
from campaign.daq.step import run_step
from pathlib import Path
folder = Path({folder!r})
daq = Replies()
daq.replies.append(json.dumps({{"files": ["big.bin"] * 10}}).encode() + b"\\n")
out = run_step(spec(folder, tcp=daq.where, attach=True, timeout_s=60), REQUEST)
kept = sum(len(f.data) for f in out.files if f.data is not None)
print(json.dumps({{"ok": out.ok, "kept": kept, "files": len(out.files),
    "hashed": sum(1 for f in out.files if f.sha256),
    "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024}}))
"""


def test_copies_of_a_big_file_stay_within_the_attachment_total(tmp_path):
    """The tester named one 60 MB file 100 times (2.7 GB held, then a MemoryError): ten
    copies are over the total already, under a 1 GiB address space."""
    big = tmp_path / "big.bin"
    with open(big, "wb") as f:
        f.truncate(60 << 20)
    code = ATTACH_COPIES.format(tests=str(Path(__file__).parent), folder=str(tmp_path))

    def limits() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))

    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=limits,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["ok"] and result["files"] == 10 and result["hashed"] == 10
    assert 0 < result["kept"] <= MAX_ATTACH_TOTAL_BYTES
    assert result["rss_mb"] < 700


# --- the processes the program leaves behind ------------------------------------------------

LEAVER = """#!PYTHON -S
import json, os, subprocess, sys, time
sys.stdin.read()
stay = subprocess.Popen([sys.executable, "-S", "-c", "import time; time.sleep(60)"])
away = subprocess.Popen(
    [sys.executable, "-S", "-c", "import time; time.sleep(60)"], start_new_session=True
)
# a daemon: double fork and setsid, its parent gone at once
if os.fork() == 0:
    os.setsid()
    if os.fork() == 0:
        open("daemon.pid", "w").write(str(os.getpid()))
        time.sleep(60)
    os._exit(0)
open("children.pid", "w").write(f"{stay.pid} {away.pid}")
while not os.path.exists("daemon.pid"):
    time.sleep(0.01)
END
"""


def _gone(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "zombie" in status


@pytest.mark.parametrize(
    "end", ["print('{}')", "time.sleep(60)"], ids=["after-an-answer", "after-a-timeout"]
)
def test_every_process_the_program_started_dies_with_its_acquisition(tmp_path, end):
    program = tmp_path / "daq.py"
    program.write_text(LEAVER.replace("PYTHON", sys.executable).replace("END", end))
    program.chmod(0o755)
    out = run_step(spec(tmp_path, ["./daq.py"], timeout_s=3.0), REQUEST)
    assert out.ok == (end == "print('{}')"), out.problem
    pids = [int(p) for p in (tmp_path / "children.pid").read_text().split()]
    pids.append(int((tmp_path / "daemon.pid").read_text()))
    deadline = time.monotonic() + 5
    while not all(map(_gone, pids)) and time.monotonic() < deadline:
        time.sleep(0.02)
    alive = [p for p in pids if not _gone(p)]
    for pid in alive:  # not left to run on after the test either
        os.kill(pid, signal.SIGKILL)
    assert alive == [], "a child of the DAQ outlived its acquisition"


# --- a Ctrl-C after the reply, while a file it names is hashed (item 2) ---------------------


def test_a_ctrl_c_while_a_replied_file_is_hashed_asks_the_operator(tmp_path, daq, monkeypatch):
    """The docs: Ctrl-C at an acquisition stops it and asks (run it again, skip, abort). It
    aborted the campaign when it came after the reply, while cts hashed a file it named."""
    from types import SimpleNamespace

    from runner_support import ScriptedOperator

    import campaign.daq.step as step
    from campaign.interrupts import MACHINE, State

    (tmp_path / "data.bin").write_bytes(b"measured")
    daq.replies += [json.dumps({"files": ["data.bin"]}).encode() + b"\n"] * 2
    real, fired = step.hashlib.sha256, []

    class Interrupted:  # the first piece hashed gets a real Ctrl-C
        def __init__(self) -> None:
            self.digest = real()

        def update(self, data: bytes) -> None:
            if not fired:
                fired.append(True)
                signal.raise_signal(signal.SIGINT)
            self.digest.update(data)

        def hexdigest(self) -> str:
            return self.digest.hexdigest()

    monkeypatch.setattr(step, "hashlib", SimpleNamespace(sha256=Interrupted))
    rig = acquiring(tmp_path, acquire={"tcp": daq.where, "timeout_s": 5})
    operator = ScriptedOperator(step_failures=["retry"])
    with MACHINE.installed(State.RUNNING):
        outcome = rig.run(operator)
    assert fired and not outcome.aborted and outcome.accepted == 2, outcome.reason
    raw = read_log(rig.log_path)
    done = [a for a in raw.decode("/cts/acquisition") if a["phase"] == "done"]
    assert [(a["index"], a["ok"], a["interrupted"]) for a in done] == [
        (1, False, True),
        (1, True, False),  # run again, as the operator chose
        (2, True, False),
    ]
    assert operator.step_failures == []  # asked: its one answer, retry, was taken
    assert [e["kind"] for e in raw.decode("/cts/event")].count("interrupt") == 1
    assert [p["decision"] for p in raw.decode("/cts/point")] == ["accepted", "accepted"]


def test_a_ctrl_c_as_the_step_returns_is_an_interrupted_step_not_an_abort(tmp_path):
    """The Ctrl-C lands as the transport hands its answer back (the wait about to end):
    the step is interrupted, the operator asked; nothing escapes to abort the campaign."""
    from runner_support import QuietDisplay

    from campaign.interrupts import MACHINE, State
    from campaign.steps import exchange
    from campaign.steps.kind import StepContext

    def answers_then_ctrl_c(spec, payload):
        signal.raise_signal(signal.SIGINT)
        return StepOutcome(True, "", Reply())

    context = StepContext("c", None, None, QuietDisplay(), {}, answers_then_ctrl_c)  # type: ignore[arg-type]
    with MACHINE.installed(State.RUNNING):
        out = exchange.run(context, spec(tmp_path, ["x"]), REQUEST)
        assert MACHINE.state is State.INTERRUPTED  # the next Ctrl-C, before an answer, aborts
    assert not out.ok and out.interrupted and "Ctrl-C" in out.problem

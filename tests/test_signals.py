"""Ctrl-C and SIGTERM, delivered deterministically at every log write and every phase.

Every signal here is a real one (`signal.raise_signal`) raised by a hook at an
exact place: half-way through an MCAP message record, in the stop command, at
an operator question, in the log's finish. Whatever lands wherever, the log is
finished with its `aborted` (or `finished`) event, both readers see the same
decisions, every decision the session counted is in it, the movers are still
and nothing is e-stopped for a second Ctrl-C.
"""

import getpass
import itertools
import math
import os
import re
import signal
from functools import cache

import pytest
from runner_support import QuietDisplay, write_matrix
from signal_support import (
    INT,
    SHORT,
    SHORT_HZ,
    TERM,
    HookedDriver,
    HookedOperator,
    Injector,
    injecting,
    our_decisions,
    standard_decisions,
)

from campaign.cli import main
from campaign.interrupts import MACHINE, AbortSignal, Machine, State
from campaign.log.reader import read_log
from campaign.log.writer import LogWriter
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner.session import RunOptions, Session
from drivers.host import HostDriver
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams

SECOND = "second Ctrl-C: aborted by script"
FIRST = "Ctrl-C: aborted by script"  # a Ctrl-C at a question (nothing moving)
SIGTERM = "SIGTERM: aborted"


def cause_of(reason):
    """What aborted, without where (R1 point 1) or where the rig was left, which every
    abort's reason ends with: checked here, its pose in test_runner_session."""
    cause, sep, left = reason.partition("; the rig ")
    assert not reason or (sep and left.startswith(("stayed at x ", "parked"))), reason
    return re.sub(r" at (R1 point 1|run R1)$", "", cause)


POINTS = 1


@cache
def short_plan(folder):
    inputs = open_inputs(write_matrix(folder, SHORT), None)
    return inputs, plan_matrix(inputs.matrix, inputs.rig)


def session(tmp_path, monkeypatch, plan, recoveries=("retry", "retry")):
    """The short campaign on sim:inf with signals at the planned hook events; the log is
    closed outside the session (and its signals), as `run_campaign` does."""
    # These tests are about the bytes of the log, not about the disk: an fsync costs
    # ~15 ms here, and hundreds of sessions run.
    monkeypatch.setattr(os, "fsync", lambda fd: None)
    inputs, planned = short_plan(tmp_path.parent)
    injector = Injector(plan)
    link = sim_link(inputs.rig, math.inf, SimParams(initial_mm=inputs.rig.park_mm))
    host = HostDriver(link, inputs.rig)
    host.connect()
    driver = HookedDriver(host, injector)
    operator = HookedOperator(recoveries=list(recoveries))
    operator.injector = injector
    path = tmp_path / "log.mcap"
    with injecting(monkeypatch, injector), LogWriter(path) as log:
        run = Session(
            inputs=inputs,
            plan=planned,
            driver=driver,
            log=log,
            operator=operator,
            display=QuietDisplay(),
            options=RunOptions(sample_hz=SHORT_HZ),
        )
        outcome = run.run()
        injector.plan = {}  # the close is the caller's (see the command-line tests)
    assert MACHINE.state is State.IDLE
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    check_log(path, outcome, driver)
    return outcome, injector


def check_log(path, outcome, driver):
    raw = read_log(path)
    assert raw.complete, raw.recovery_note
    ours = our_decisions(path)
    assert ours == standard_decisions(path)
    assert len(ours) == outcome.saved  # every decision the session made is in the log
    events = [e["kind"] for e in raw.decode("/cts/event")]
    assert events[-1] == ("aborted" if outcome.aborted else "finished")
    if not outcome.aborted:
        assert outcome.accepted == POINTS
    assert not driver.status().moving
    assert driver.estops == 0  # a second Ctrl-C aborts; it never became an e-stop


@pytest.fixture(scope="module")
def clean_events(tmp_path_factory):
    """The hook events of the short campaign with no signal, and after one Ctrl-C
    (taken at the first sample of a move, then retried)."""
    monkeypatch = pytest.MonkeyPatch()
    try:
        _, clean = session(tmp_path_factory.mktemp("clean"), monkeypatch, {})
        n0 = clean.first("/cts/samples:move")
        _, once = session(tmp_path_factory.mktemp("once"), monkeypatch, {n0: [INT]})
    finally:
        monkeypatch.undo()
    return clean.events, n0, once.events


# --- the state machine itself ----------------------------------------------------------


@pytest.mark.parametrize(
    ("state", "signum", "after", "raises"),
    [
        (State.RUNNING, INT, State.INTERRUPTED, KeyboardInterrupt),
        (State.RUNNING, TERM, State.ABORTING, AbortSignal),
        (State.INTERRUPTED, INT, State.ABORTING, AbortSignal),
        (State.INTERRUPTED, TERM, State.ABORTING, AbortSignal),
        (State.ABORTING, INT, State.ABORTING, None),
        (State.ABORTING, TERM, State.ABORTING, None),
        (State.FINISHING, INT, State.FINISHING, None),
        (State.FINISHING, TERM, State.FINISHING, None),
    ],
)
def test_each_state_and_signal(state, signum, after, raises):
    machine = Machine(state=state, _installs=1)
    machine.on_signal(signum)  # outside any wait: only recorded
    assert machine.state is after
    if raises is None:
        machine.checkpoint()
        assert machine.ignored == 1
        return
    with machine.shielded():  # never inside a shielded section
        machine.checkpoint()
    with pytest.raises(raises):
        machine.checkpoint()
    machine.checkpoint()  # delivered once


def test_a_signal_during_a_wait_interrupts_it_but_not_a_write_inside_it():
    machine = Machine(state=State.RUNNING, _installs=1)
    with pytest.raises(KeyboardInterrupt):
        with machine.waiting():
            with machine.shielded():
                machine.on_signal(INT)  # a log write inside the wait: it finishes first
                written = True
    assert written and machine.state is State.INTERRUPTED
    with pytest.raises(AbortSignal, match="second Ctrl-C"):
        with machine.waiting():
            machine.on_signal(INT)
    machine.handled()
    assert machine.state is State.ABORTING  # an abort is never undone


def test_starting_interrupts_at_once_and_the_operator_answer_rearms():
    machine = Machine(state=State.STARTING, _installs=1)
    with pytest.raises(KeyboardInterrupt):
        machine.on_signal(INT)
    machine = Machine(state=State.INTERRUPTED, _installs=1)
    machine.handled()  # retry or skip: the next Ctrl-C is a first one again
    machine.on_signal(INT)
    assert machine.state is State.INTERRUPTED


# --- item 1: a Ctrl-C inside any log write ---------------------------------------------


def test_a_ctrl_c_inside_any_write_never_tears_the_log(tmp_path, monkeypatch, clean_events):
    """One SIGINT half-way through every message record of the campaign in turn (the
    operator retries): the chunk is never poisoned, so the readers agree on every
    decision and the log is finished."""
    events, _, _ = clean_events
    writes = [n for n, phase in enumerate(events, 1) if phase.startswith("/")]
    assert len(writes) > 20
    interrupted = 0
    for n in writes:
        folder = tmp_path / str(n)
        folder.mkdir()
        outcome, _ = session(folder, monkeypatch, {n: [INT]})
        interrupted += outcome.retried  # a retry is not a repeat (issue 23 item 7)
        assert outcome.repeated == 0
        if outcome.aborted:  # a Ctrl-C at a park leg aborts; never a torn log
            assert cause_of(outcome.reason) == FIRST
    assert interrupted >= 5  # those in the point's moves and settling: stopped, retried


# --- item 10: every pair of signals at every phase -------------------------------------


def finished_at(events):
    """The hook event that writes the `finished` event (the session's last message)."""
    return max(n for n, phase in enumerate(events, 1) if phase == "/cts/event")


@pytest.mark.parametrize(("first", "second"), list(itertools.product([INT, TERM], repeat=2)))
def test_every_pair_of_signals_at_every_phase(tmp_path, monkeypatch, clean_events, first, second):
    """Both at the same instant (a second Ctrl-C within 50 ms of the first), at the first
    event of every phase of a clean campaign (and at its `finished` event)."""
    events, _, _ = clean_events
    phases = {phase: events.index(phase) + 1 for phase in events if phase != "finish"}
    phases["finished"] = finished_at(events)
    for phase, n in phases.items():
        folder = tmp_path / str(n)
        folder.mkdir()
        outcome, _ = session(folder, monkeypatch, {n: [first, second]})
        if n >= finished_at(events):  # everything was done: the signals change nothing
            assert not outcome.aborted, phase
            continue
        assert outcome.aborted, phase
        # Both came before either could be taken: the second decides, nobody is asked.
        if TERM in (first, second):
            assert cause_of(outcome.reason) == SIGTERM, phase
        else:
            assert cause_of(outcome.reason) == SECOND, phase
        # A decision being written is written whole and counts; nothing is repeated.
        decided = n >= events.index("/cts/point") + 1
        assert (outcome.retried, outcome.repeated, outcome.accepted) == (0, 0, int(decided))


@pytest.mark.parametrize("second", [INT, TERM])
def test_a_second_signal_at_every_phase_after_a_first_ctrl_c(
    tmp_path, monkeypatch, clean_events, second
):
    """The first Ctrl-C at the first sample of a move; the second at the first event of
    every phase after it: the stop, the interrupted leg's command, the interrupt event,
    the question, the retried attempt."""
    _, n0, once = clean_events
    later = {}
    for n, phase in enumerate(once, 1):
        if n0 < n < finished_at(once):
            later.setdefault(phase, n)
    assert {"stop", "prompt:recover", "/cts/command", "/cts/event"} <= set(later)
    # The answer (retry) counts once it is logged, whole: its /cts/point and the marker that
    # goes with it (one durable write). Until then a second signal aborts.
    point_at = once.index("/cts/point", once.index("prompt:recover")) + 1
    before_the_answer = point_at + (once[point_at] == "/cts/markers")
    for phase, n in later.items():
        folder = tmp_path / str(n)
        folder.mkdir()
        outcome, _ = session(folder, monkeypatch, {n0: [INT], n: [second]})
        if n <= before_the_answer:  # still stopping and asking: the second signal aborts
            assert outcome.aborted, phase
            assert cause_of(outcome.reason) == (SECOND if second == INT else SIGTERM), phase
            # The retry being logged is logged whole; it is never carried out.
            assert (outcome.retried, outcome.accepted) == (int(n >= point_at), 0), phase
        elif second == TERM:
            assert outcome.aborted and cause_of(outcome.reason) == SIGTERM, phase
        else:  # after the answer (retry): a first Ctrl-C again, retried or at a question
            assert cause_of(outcome.reason) in ("", FIRST), phase


def test_sigterm_aborts_at_once_and_later_signals_change_nothing(tmp_path, monkeypatch):
    outcome, injector = session(tmp_path, monkeypatch, {})
    n = injector.first("/cts/samples:move")
    folder = tmp_path / "term"
    folder.mkdir()
    plan = {n: [TERM], n + 1: [INT], n + 2: [INT], n + 3: [TERM]}
    outcome, injector = session(folder, monkeypatch, plan)
    assert outcome.aborted and cause_of(outcome.reason) == SIGTERM
    assert outcome.accepted == 0 and our_decisions(folder / "log.mcap") == [("R1", 1, "aborted")]
    assert "prompt:recover" not in injector.events  # nobody was asked


# --- the command line: exit 1, one line, the log finished -------------------------------


def cli(tmp_path, monkeypatch, capsys, phase, signals):
    """`cts run --yes` in this process, `signals` at the first event of `phase`."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # as in `session`
    matrix = write_matrix(tmp_path, SHORT)
    log = tmp_path / "run.mcap"
    clean = Injector()
    with injecting(monkeypatch, clean):
        assert main_code(capsys, matrix, tmp_path / "clean.mcap") == (0, "")
    injector = Injector({clean.first(phase): signals})
    with injecting(monkeypatch, injector):
        code, err = main_code(capsys, matrix, log)
    return code, err, log, matrix


def main_code(capsys, matrix, log):
    with pytest.raises(SystemExit) as info:
        main(
            [
                "run",
                str(matrix),
                "--driver",
                "sim:inf",
                "--yes",
                "--log",
                str(log),
                "--sample-hz",
                str(SHORT_HZ),
            ]
        )
    _, err = capsys.readouterr()
    return info.value.code or 0, err


@pytest.mark.parametrize(
    ("phase", "signals", "reason"),
    [
        ("/cts/samples:move", [INT, INT], SECOND),
        ("/cts/samples:settle", [INT, TERM], SIGTERM),
        ("/cts/point", [TERM, INT], SIGTERM),
        ("finish", [INT, INT], None),  # the session has ended: the close is not cut short
    ],
)
def test_two_signals_under_yes_exit_1_with_one_line_and_a_finished_log(
    tmp_path, monkeypatch, capsys, phase, signals, reason
):
    code, err, log, matrix = cli(tmp_path, monkeypatch, capsys, phase, signals)
    assert "Traceback" not in err
    assert read_log(log).complete
    assert our_decisions(log) == standard_decisions(log)
    if reason is None:
        assert (code, err) == (0, "")
        return
    assert code == 1
    # Who (the login name under --yes without --operator), where, and where the rig was left.
    who = getpass.getuser()
    reason = reason.replace("script", who)
    head, _, tail = err.partition("; continue with: ")
    assert tail == f"cts run {matrix} --resume {log}\n"
    assert head.startswith("cts: aborted: ") and cause_of(head.removeprefix("cts: aborted: ")) == (
        reason
    )


def test_a_ctrl_c_in_any_other_command_is_one_line_and_exit_1(monkeypatch, capsys):
    """Typer makes a KeyboardInterrupt in a command a silent exit 130."""
    import schemas.matrix_schema

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(schemas.matrix_schema, "run_matrix_schema", interrupted)
    with pytest.raises(SystemExit) as info:
        main(["schema"])
    assert info.value.code == 1
    assert capsys.readouterr().err == "cts: interrupted\n"


def test_a_closed_terminal_sighup_during_a_move_stops_and_logs_why(tmp_path, monkeypatch):
    """SIGHUP (the terminal closed, ssh dropped): taken as SIGTERM, the cause in the log."""
    outcome, injector = session(tmp_path, monkeypatch, {})
    n = injector.first("/cts/samples:move")
    folder = tmp_path / "hup"
    folder.mkdir()
    outcome, injector = session(folder, monkeypatch, {n: [signal.SIGHUP]})
    assert outcome.aborted
    assert cause_of(outcome.reason) == "SIGHUP (the terminal closed): aborted"
    assert our_decisions(folder / "log.mcap") == [("R1", 1, "aborted")]
    raw = read_log(folder / "log.mcap")
    assert raw.ending.startswith("aborted: SIGHUP (the terminal closed): aborted")


@pytest.mark.parametrize("lines", [1, 3])
def test_stdout_closed_under_a_run_stops_the_movers_and_logs_it(tmp_path, lines):
    """`cts run ... | head -N`: the pipe closes after N lines; the campaign must not end
    silently (rich would exit the process; click swallows a broken pipe and exits 1 without a
    word), nor go on unseen: the movers stop, the log says why, and so does stderr."""
    import subprocess
    import sys

    matrix = write_matrix(tmp_path)
    log = tmp_path / "run.mcap"
    run = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--yes",
            "--log",
            str(log),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    assert run.stdout is not None
    for _ in range(lines):
        run.stdout.readline()
    run.stdout.close()  # what `head -N` does
    _, err = run.communicate(timeout=60)
    assert run.returncode == 1 and b"Traceback" not in err
    raw = read_log(log)
    assert raw.complete and raw.ending.startswith("aborted: the terminal or stdout was lost")
    kinds = [e["kind"] for e in raw.decode("/cts/event")]
    assert kinds[-1] == "aborted"
    said = err.decode().strip().splitlines()
    assert said[-1].startswith("cts: aborted: the terminal or stdout was lost"), err
    assert f"--resume {log}" in said[-1]


def test_any_command_whose_stdout_closes_says_so_on_stderr(monkeypatch, capsys):
    """click turns a broken pipe into a silent exit 1: every command says why it stopped."""
    import campaign.output

    def closed(*args, **kwargs):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(campaign.output, "print_json", closed)
    with pytest.raises(SystemExit) as info:
        main(["ik", "--x", "10", "--y", "-5", "--alpha", "0", "--json"])
    assert info.value.code == 1
    assert capsys.readouterr().err == (
        "cts: stdout was closed (broken pipe): the output stopped there\n"
    )

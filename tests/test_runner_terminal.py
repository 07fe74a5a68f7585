"""A scripted operator at a real terminal (a pseudo-terminal) answers every prompt of `cts run`."""

import io
import os
import sys

import pytest
from runner_support import write_matrix
from terminal_support import Terminal

from campaign.log.reader import read_log
from campaign.runner.operator import Action, TerminalOperator


def test_operator_answers_every_prompt_on_a_terminal(tmp_path):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "session.mcap"
    term = Terminal(
        [
            sys.executable,
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--log",
            str(log),
            "--operator",
            "alice",
        ],
        cwd=tmp_path,
    )
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("home")
    term.expect("Type 'go' when done, or 'abort':")  # R1: mount theta 0, set Mach 0.8
    term.send("go")
    term.expect("[a]ccept (Enter), [r]epeat, [s]kip, [n]ote, a[b]ort?")  # R1 point 1
    term.send("n")
    term.expect("note:")
    term.send("transition looked rough")
    term.expect("a[b]ort?")
    term.send("")  # accept
    term.expect("a[b]ort?")  # R1 point 2
    term.send("r")
    term.expect("attempt 2")
    term.expect("a[b]ort?")
    term.send("a")
    term.expect("a[b]ort?")  # R1 point 3
    term.send("maybe")
    term.expect("'maybe' is not one of a, r, s, n, b")
    term.expect("a[b]ort?")  # asked again (what is typed before a prompt is thrown away)
    term.send("s")
    term.expect("reason for skipping (Enter for none):")
    term.send("too close to the pylon")
    term.expect("-> skipped R1 point 3, attempt 1: too close to the pylon")
    term.expect("Stop the tunnel and change the sting tip at theta = 4 deg")
    term.expect("Type 'go' when done")
    term.send("go")
    term.expect("a[b]ort?")  # R2 point 1
    term.send("b")
    term.expect("Abort the campaign? [p]ark the movers (checked move), [s]tay")
    term.send("c")  # not after all: asked again
    term.expect("a[b]ort?")
    term.send("b")
    term.expect("Abort the campaign?")
    term.send("p")
    term.expect("-> aborting: the movers go to park")
    # Who aborted, where, and where the rig was left (issue 23 item 2).
    term.expect("cts: aborted: aborted by alice at R2 point 1; the rig parked; continue with:")
    assert term.wait() == 1

    raw = read_log(log)
    points = raw.decode("/cts/point")
    assert [(p["run"], p["index"], p["decision"]) for p in points] == [
        ("R1", 1, "accepted"),
        ("R1", 2, "repeated"),
        ("R1", 2, "accepted"),
        ("R1", 3, "skipped"),
        ("R2", 1, "aborted"),
    ]
    assert points[0]["note"] == "transition looked rough"
    # What the operator typed is the note; the cause is the reason.
    assert (points[3]["note"], points[3]["reason"]) == ("", "too close to the pylon")
    assert (points[4]["note"], points[4]["reason"]) == (
        "",
        "aborted by alice at R2 point 1; the rig goes to park (a checked move)",
    )
    assert {p["operator"] for p in points} == {"alice"}
    assert {p["mode"] for p in points} == {"interactive"}
    # The abort chose park: one checked move there, logged, after R2 point 1.
    assert [e["kind"] for e in raw.decode("/cts/event")][-2:] == ["park", "aborted"]
    last = raw.decode("/cts/command")[-1]
    assert (last["purpose"], last["outcome"]) == ("park", "done")
    conditions = read_log(log).decode("/cts/conditions")
    assert [(c["run"], c["theta_deg"], c["operator"]) for c in conditions] == [
        ("R1", 0.0, "alice"),
        ("R2", 4.0, "alice"),
    ]
    assert read_log(log).complete


def test_typed_ahead_input_never_answers_the_next_conditions_prompt(tmp_path):
    """A double Enter (and even a 'go' typed ahead) at run R1's last accept prompt must not
    set run R2's tunnel: it is thrown away before R2's prompt; a bare Enter asks again."""
    matrix = write_matrix(tmp_path)
    log = tmp_path / "session.mcap"
    term = Terminal(
        [
            sys.executable,
            "-m",
            "campaign",
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--log",
            str(log),
            "--operator",
            "bob",
        ],
        cwd=tmp_path,
    )
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("")  # a bare Enter homes nothing
    term.expect("type 'home' to go on, or 'abort'")
    term.expect("Type 'home' to reference them")
    term.send("y")  # nor does the old yes
    term.expect("type 'home' to go on, or 'abort'")
    term.expect("Type 'home' to reference them")
    term.send("home")
    term.expect("Type 'go' when done, or 'abort':")  # R1
    term.send("")  # a bare Enter sets no tunnel
    term.expect("type 'go' to go on, or 'abort'")
    term.expect("Type 'go' when done")
    term.send("go")
    for _ in range(2):  # R1 points 1 and 2
        term.expect("a[b]ort?")
        term.send("a")
    term.expect("a[b]ort?")  # R1 point 3, the last of the run
    os.write(term.master, b"\n\ngo\n")  # accept, then keys that ran ahead of the screen
    term.expect("Stop the tunnel and change the sting tip at theta = 4 deg")
    term.expect("Type 'go' when done, or 'abort':")  # R2: still waiting for a person
    term.send("abort")
    assert term.wait() == 1

    raw = read_log(log)
    assert [(c["run"], c["operator"]) for c in raw.decode("/cts/conditions")] == [("R1", "bob")]
    assert [(p["run"], p["index"], p["decision"]) for p in raw.decode("/cts/point")] == [
        ("R1", 1, "accepted"),
        ("R1", 2, "accepted"),
        ("R1", 3, "accepted"),
    ]
    # Nothing moved for R2: the last leg is the park leg before its sting change.
    commands = raw.decode("/cts/command")
    assert not [c for c in commands if c["run"] == "R2"]
    assert commands[-1]["purpose"] == "theta-change"
    assert [e["kind"] for e in raw.decode("/cts/event")][-1] == "aborted"


def operator_typing(text):
    out = io.StringIO()
    return TerminalOperator("carol", stdin=io.StringIO(text), stdout=out), out


@pytest.mark.parametrize(
    ("action", "typed", "granted", "asked"),
    [
        (Action.RESET, "\ny\nyes\nreset\n", True, 4),
        (Action.RESET, "\nRESET\n", True, 2),
        (Action.HOME, "\nreset\nhome\n", True, 3),
        (Action.RESET, "\n\nabort\n", False, 3),
        (Action.HOME, "\n", False, 2),  # then end of input: nobody is there
    ],
)
def test_reset_and_home_take_the_word_itself(action, typed, granted, asked):
    operator, out = operator_typing(typed)
    assert operator.permit(action, "The CTS reports ESTOP (ESTOP).") is granted
    assert out.getvalue().count(f"Type '{action}'") == asked


def test_the_tunnel_is_set_on_go_only():
    operator, out = operator_typing("\nok\ngo\n")
    assert operator.set_conditions("Run R1: Set the tunnel to Mach 0.8 at 1 bar.") is True
    assert out.getvalue().count("Type 'go' when done") == 3
    operator, _ = operator_typing("\n")
    assert operator.set_conditions("Run R1: ...") is False  # end of input: abort


def cts_run(tmp_path, *extra, operator="alice"):
    matrix = write_matrix(tmp_path)
    log = tmp_path / "session.mcap"
    args = [sys.executable, "-m", "campaign", "run", str(matrix), "--driver", "sim:inf"]
    args += ["--log", str(log), "--operator", operator, *extra]
    return Terminal(args, cwd=tmp_path), log, matrix


CTRL_C_QUESTION = (
    "Ctrl-C: abort the campaign? [p]ark the movers (checked move), [s]tay where they are, "
    "or [c]ancel (back to the question; Ctrl-C again aborts):"
)


def test_a_ctrl_c_at_the_decision_prompt_asks_and_a_second_aborts_keeping_the_point(tmp_path):
    """Issue 23 item 1: a Ctrl-C typed at the decision prompt asks (park, stay, cancel);
    cancel asks the question again; a second Ctrl-C aborts, and the point just measured is
    in the log with its measurement, who aborted and where the rig was left (item 2)."""
    term, log, matrix = cts_run(tmp_path)
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("home")
    term.expect("Type 'go' when done, or 'abort':")
    term.send("go")
    term.expect("a[b]ort?")  # R1 point 1
    term.ctrl_c()
    term.expect(CTRL_C_QUESTION)
    term.send("c")  # cancel: the same question again, nothing decided
    term.expect("a[b]ort?")
    term.send("a")
    term.expect("-> accepted R1 point 1, attempt 1")
    term.expect("a[b]ort?")  # R1 point 2
    term.ctrl_c()
    term.expect(CTRL_C_QUESTION)
    term.ctrl_c()  # a second Ctrl-C aborts, the movers where they are
    term.expect("cts: aborted: second Ctrl-C: aborted by alice at R1 point 2; the rig stayed at x ")
    term.expect(f"; continue with: cts run {matrix} --resume {log}")
    assert term.wait() == 1
    raw = read_log(log)
    assert raw.complete
    points = raw.decode("/cts/point")
    assert [(p["run"], p["index"], p["decision"]) for p in points] == [
        ("R1", 1, "accepted"),
        ("R1", 2, "aborted"),
    ]
    aborted = points[1]
    assert aborted["measured"] is not None and aborted["in_tolerance"] is True  # kept
    assert aborted["measured"]["x_mm"] == pytest.approx(20.0, abs=0.05)
    assert aborted["reason"].startswith(
        "second Ctrl-C: aborted by alice at R1 point 2; the rig stays at x 20.0"
    )
    assert raw.ending.startswith("aborted: second Ctrl-C: aborted by alice at R1 point 2;")


@pytest.mark.parametrize(
    ("prompt", "answer", "what", "left"),
    [
        ("a[b]ort?", "p", "the decision prompt", "the rig parked"),
        ("a[b]ort?", "s", "the decision prompt", "the rig stayed at x 10.0"),
        ("Type 'go' when done, or 'abort':", "s", "the conditions prompt", "the rig stayed at x "),
    ],
)
def test_a_ctrl_c_at_a_prompt_then_park_or_stay_aborts_as_chosen(
    tmp_path, prompt, answer, what, left
):
    """The question after a Ctrl-C at a prompt is the interrupted move's: park (a checked
    move, logged) or stay, and the abort says so, with the point's measurement kept."""
    term, log, _ = cts_run(tmp_path)
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("home")
    if prompt.startswith("a["):
        term.expect("Type 'go' when done, or 'abort':")
        term.send("go")
    term.expect(prompt)
    term.ctrl_c()
    term.expect(CTRL_C_QUESTION)
    term.send(answer)
    term.expect(f"cts: aborted: Ctrl-C at {what}: aborted by alice")
    term.expect(left)
    assert term.wait() == 1
    raw = read_log(log)
    points = raw.decode("/cts/point")
    if prompt.startswith("a["):
        (point,) = points
        assert (point["index"], point["decision"]) == (1, "aborted")
        assert point["measured"]["x_mm"] == pytest.approx(10.0, abs=0.05)
        going = "the rig goes to park (a checked move)" if answer == "p" else "the rig stays at x"
        assert f"Ctrl-C at {what}: aborted by alice at R1 point 1; {going}" in point["reason"]
    else:
        assert points == []  # nothing was measured: the run had not started
    kinds = [e["kind"] for e in raw.decode("/cts/event")]
    assert kinds[-2:] == (["park", "aborted"] if answer == "p" else ["home", "aborted"])
    if answer == "p":
        assert raw.decode("/cts/command")[-1]["purpose"] == "park"


NEAR_PARK = """\
campaign: run-control
runs:
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.5
    points:
      - {x_mm: 270, y_mm: -10, alpha_deg: 0, settle_s: 30}
      - {x_mm: 265, y_mm: -10, alpha_deg: 0}
      - {x_mm: 260, y_mm: -12, alpha_deg: 0}
"""


def test_pause_while_settling_and_skip_ahead_at_the_prompt_typed_at_a_terminal(tmp_path):
    """Issue 23 item 15 as an operator types it: `p` while the point settles (1.5 s of the
    wall clock at sim:20) holds the rig there until `go`; `k` at the decision prompt skips
    the next point before it is moved to, with the reason typed."""
    matrix = write_matrix(tmp_path, NEAR_PARK)
    log = tmp_path / "session.mcap"
    args = [sys.executable, "-m", "campaign", "run", str(matrix), "--driver", "sim:20"]
    term = Terminal([*args, "--log", str(log), "--operator", "alice"], cwd=tmp_path)
    term.expect("Type 'home' to reference them, or 'abort':")
    term.send("home")
    term.expect("Type 'go' when done, or 'abort':")
    term.send("go")
    term.expect("settle at R1 point 1: x ")
    term.send("p")  # typed while it settles
    term.expect("Paused at R1 point 1: the rig holds at x 2")
    term.expect("Paused at R1 point 1. Type 'go' to go on, or 'abort':")
    term.send("go")
    term.expect("([p]ause, s[k]ip ahead, [g]o to RUN INDEX)")
    term.send("k")
    term.expect("reason for skipping the next point (Enter for none):")
    term.send("the pylon fairing is loose")
    term.expect("-> skipped R1 point 2 ahead: it will not be moved to")
    term.expect("a[b]ort?")  # R1 point 1's own decision, still to take
    term.send("a")
    term.expect("[3/3] R1 point 3")
    term.expect("a[b]ort?")
    term.send("a")
    assert term.wait(timeout_s=120) == 0
    raw = read_log(log)
    assert [(p["index"], p["decision"]) for p in raw.decode("/cts/point")] == [
        (2, "skipped"),
        (1, "accepted"),
        (3, "accepted"),
    ]
    assert raw.decode("/cts/point")[0]["reason"] == (
        "the pylon fairing is loose (at R1 point 1, before it was moved to)"
    )
    kinds = [e["kind"] for e in raw.decode("/cts/event")]
    assert kinds.index("pause") + 1 == kinds.index("resume")
    assert all(c["index"] != 2 for c in raw.decode("/cts/command"))

"""The campaign session end to end on the simulated rig: decisions, faults, Ctrl-C.

Every fault the simulator can inject is driven through the runner: the movers
end stopped, the event and the decision are in the log, and no further move
command follows the fault unless the operator retried.
"""

import math
import re

import pytest
from runner_support import POINTS, QuietDisplay, ScriptedOperator, sim_session

from campaign.log.reader import read_log
from campaign.planning.approach import Approach
from campaign.runner.operator import AutoOperator, Control, RunCommand
from campaign.runner.session import RunOptions
from cts_core.gate import MoveGate
from drivers.sim.faults import StallAt, SwitchAt
from drivers.status import State


def decisions(path):
    return [(d["run"], d["index"], d["decision"]) for d in read_log(path).decode("/cts/point")]


def moves(path):
    """The points moved to, in order: one entry per attempt (an approach may take two legs)."""
    seen = []
    for c in read_log(path).decode("/cts/command"):
        key = (c["run"], c["index"], c["attempt"])
        if not seen or seen[-1] != key:
            seen.append(key)
    return [(run, index) for run, index, _ in seen]


def events(path):
    return [(e["kind"], e["message"]) for e in read_log(path).decode("/cts/event")]


def test_whole_campaign_accepted_within_tolerance(tmp_path):
    rig = sim_session(tmp_path)
    outcome = rig.run(AutoOperator(simulator=True))
    assert not outcome.aborted and outcome.accepted == POINTS
    raw = read_log(rig.log_path)
    points = raw.decode("/cts/point")
    assert [(p["run"], p["index"]) for p in points] == [
        ("R1", 1),
        ("R1", 2),
        ("R1", 3),
        ("R2", 1),
        ("R2", 2),
    ]
    for p in points:
        assert p["decision"] == "accepted" and p["in_tolerance"] is True
        assert abs(p["error"]["x_mm"]) < 0.05 and abs(p["error"]["alpha_deg"]) < 0.01
    # Every point was sampled while moving and settling; the movers went to park between
    # the runs (theta 0 -> 4) and at the end.
    samples = raw.decode("/cts/samples")
    for run, index in [("R1", 1), ("R2", 2)]:
        phases = {s["phase"] for s in samples if (s["run"], s["index"]) == (run, index)}
        assert phases == {"move", "settle"}
    assert moves(rig.log_path) == [
        ("R1", 1),
        ("R1", 2),
        ("R1", 3),
        ("park", 0),
        ("R2", 1),
        ("R2", 2),
        ("park", 0),
    ]
    conditions = raw.decode("/cts/conditions")
    assert [(c["run"], c["mach"], c["theta_deg"]) for c in conditions] == [
        ("R1", 0.8, 0.0),
        ("R2", 0.9, 4.0),
    ]
    final = rig.driver.status()
    assert final.steps_mm(rig.inputs.rig) == pytest.approx(rig.inputs.rig.park_mm, abs=0.003)


def test_backlash_compensation_keeps_the_pose_error_down(tmp_path):
    """Without it the Y movers arrive from opposite sides at point 1 (from park, dyf rises,
    dym falls): the 0.02 mm backlash tilts the support and the sting's lever multiplies it."""
    errors = {}
    for direction in (0, 1):
        folder = tmp_path / str(direction)
        folder.mkdir()
        rig = sim_session(folder)
        rig.run(ScriptedOperator(), options=RunOptions(approach=Approach(direction)))
        first = read_log(rig.log_path).decode("/cts/point")[0]["error"]
        errors[direction] = math.hypot(first["x_mm"], first["y_mm"])
    assert errors[0] > 0.04
    # What is left is the simulator's repeatability (a few micrometres per mover, through
    # the sting's lever): well under half the uncompensated error.
    assert errors[1] < 0.02


def test_every_operator_answer_is_logged(tmp_path):
    rig = sim_session(tmp_path)
    outcome = rig.run(ScriptedOperator(reviews=["r", "a", "s", "b"]))
    assert outcome.aborted and outcome.accepted == 1 and outcome.skipped == 1
    assert decisions(rig.log_path) == [
        ("R1", 1, "repeated"),
        ("R1", 1, "accepted"),
        ("R1", 2, "skipped"),
        ("R1", 3, "aborted"),
    ]
    raw = read_log(rig.log_path)
    assert [p["attempt"] for p in raw.decode("/cts/point")] == [1, 2, 1, 1]
    assert [p["note"] for p in raw.decode("/cts/point")][:2] == ["scripted r", "scripted a"]
    # The skipped point was measured, but a skip has no measurement and no verdict.
    skipped = raw.decode("/cts/point")[2]
    assert (skipped["measured"], skipped["error"], skipped["in_tolerance"]) == (None, None, None)
    assert raw.decode("/cts/point")[1]["in_tolerance"] is True
    # Nothing moved after the abort.
    assert moves(rig.log_path) == [("R1", 1), ("R1", 1), ("R1", 2), ("R1", 3)]
    assert events(rig.log_path)[-1][0] == "aborted"
    # The closing record says how it ended and what is left (R1 3 aborted, R2 not started).
    outcome = dict(raw.metadata["cts.outcome"])
    cause = outcome.pop("cause")
    assert outcome == {
        "ended": "aborted",
        "accepted": "1",
        "skipped": "1",
        "repeated": "1",
        "retried": "0",
        "not_done": "3",
    }
    # Who aborted, at which point, and where the rig was left (issue 23 item 2).
    assert cause.startswith("aborted by script at R1 point 3; the rig stayed at x ")
    assert left_at(cause) == pytest.approx((40.0, -30.0, 0.0), abs=0.05)
    assert raw.ending == f"aborted: {cause} (1 accepted, 1 skipped, 3 not done)"
    # The aborted point's decision keeps what it measured, and says where the rig stays.
    aborted = raw.decode("/cts/point")[3]
    assert aborted["measured"] is not None and aborted["in_tolerance"] is True
    assert aborted["reason"].startswith("aborted by script at R1 point 3; the rig stays at x ")


def left_at(reason):
    """The pose a reason says the rig was left at: (x, y, alpha)."""
    found = re.search(r"at x (-?[\d.]+) y (-?[\d.]+) mm alpha (-?[\d.]+) deg$", reason)
    assert found, reason
    return tuple(float(v) for v in found.groups())


@pytest.mark.parametrize(
    ("fault", "error"),
    [
        (StallAt("dyf", 0.5), "Stall"),
        (SwitchAt("dx_max", 0.4), "LimitSwitchTripped"),
        (SwitchAt("presence", 0.3), "PresenceTripped"),
    ],
)
def test_motion_faults_stop_log_and_abort_under_yes(tmp_path, fault, error):
    rig = sim_session(tmp_path)
    rig.driver.link.device.model.inject(fault)
    outcome = rig.run(AutoOperator(simulator=True))
    assert outcome.aborted and outcome.accepted == 0
    assert decisions(rig.log_path) == [("R1", 1, "aborted")]
    assert moves(rig.log_path) == [("R1", 1)]  # no further motion command
    assert any(kind == "fault" and error in msg for kind, msg in events(rig.log_path))
    assert not rig.driver.status().moving


def test_stall_then_retry_completes_the_campaign(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver.link.device.model.inject(StallAt("dx", 0.5))
    operator = ScriptedOperator(recoveries=["retry"])
    outcome = rig.run(operator)
    assert not outcome.aborted and outcome.accepted == POINTS
    assert decisions(rig.log_path)[:2] == [("R1", 1, "repeated"), ("R1", 1, "accepted")]
    assert any("Stall" in q for q in operator.asked)
    # The stall faulted the CTS: reset and homed again, each asked and logged.
    assert [q for q in operator.asked if q.startswith(("reset", "home"))] == [
        "home: The movers are not referenced.",
        "reset: The CTS reports FAULT (STALL).",
        "home: The movers are not referenced.",
    ]
    assert [e for e in events(rig.log_path) if e[0] in ("reset", "home")] == [
        (
            "home",
            "referencing the movers on the potentiometers before the campaign (decided by script)",
        ),
        ("reset", "resetting the CTS from FAULT (STALL) after the fault (decided by script)"),
        (
            "home",
            "referencing the movers on the potentiometers again after the fault "
            "(decided by script)",
        ),
    ]


class NoReset(ScriptedOperator):
    def permit(self, action, situation):
        super().permit(action, situation)
        return action != "reset"  # the operator types 'abort' at the reset question


def test_a_fault_is_reset_only_on_the_operators_word(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver.link.device.model.inject(StallAt("dx", 0.5))
    outcome = rig.run(NoReset(recoveries=["retry"]))
    assert outcome.aborted and outcome.accepted == 0
    assert decisions(rig.log_path) == [("R1", 1, "aborted")]
    note = read_log(rig.log_path).decode("/cts/point")[0]["reason"]
    assert note.startswith("FAULT (Stall) during the approach leg to R1 point 1: ")
    assert "; the movers stopped at x " in note
    assert "; the CTS is in FAULT (STALL) and was not reset; the rig stays at x " in note
    assert rig.driver.link.device.model.state is State.FAULT  # nothing reset it
    assert [k for k, _ in events(rig.log_path)] == ["home", "fault", "aborted"]
    assert moves(rig.log_path) == [("R1", 1)]


def test_limit_switch_then_skip_goes_on_from_where_it_stopped(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver.link.device.model.inject(SwitchAt("dx_min", 0.5))
    outcome = rig.run(ScriptedOperator(recoveries=["skip"]))
    assert not outcome.aborted and outcome.skipped == 1 and outcome.accepted == POINTS - 1
    assert decisions(rig.log_path)[0] == ("R1", 1, "skipped")


def test_a_momentary_presence_trip_can_be_retried(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver.link.device.model.inject(SwitchAt("presence", 0.2))
    outcome = rig.run(ScriptedOperator(recoveries=["retry"]))
    assert not outcome.aborted and outcome.accepted == POINTS
    assert decisions(rig.log_path)[:2] == [("R1", 1, "repeated"), ("R1", 1, "accepted")]


class AtPoint(QuietDisplay):
    """Runs `action` when the point with this number (1-based, in order) starts."""

    def __init__(self, number, action):
        super().__init__()
        self.number, self.action = number, action

    def point_started(self, planned, attempt, done, total, left_s):
        if done == self.number and attempt == 1:
            self.action()


def test_a_blocked_presence_sensor_refuses_motion_until_abort(tmp_path):
    rig = sim_session(tmp_path)
    model = rig.driver.link.device.model
    display = AtPoint(1, lambda: setattr(model, "presence", True))  # something in the hole
    outcome = rig.run(ScriptedOperator(recoveries=["retry"]), display)
    assert outcome.aborted and outcome.accepted == 0
    assert decisions(rig.log_path) == [("R1", 1, "repeated"), ("R1", 1, "aborted")]
    assert rig.driver.status().steps_mm(rig.inputs.rig) == rig.inputs.rig.park_mm  # never moved


@pytest.mark.parametrize(
    ("setup", "error", "device_hears_estop"),
    [
        (lambda f: setattr(f, "drop_replies", 1000), "LinkLost", True),
        (lambda f: setattr(f, "corrupt_replies", 1000), "CorruptLink", True),
        # A dead link carries no e-stop: the device's heartbeat watchdog stops it
        # (tested on the wired backends in test_drivers_faults.py).
        (lambda f: setattr(f, "lose_link_after_commands", 3), "LinkLost", False),
    ],
)
def test_link_faults_abort_with_the_movers_stopped(tmp_path, setup, error, device_hears_estop):
    rig = sim_session(tmp_path)
    faults = rig.driver.link.device.link_faults
    display = AtPoint(2, lambda: setup(faults))
    outcome = rig.run(ScriptedOperator(recoveries=["retry"]), display)
    assert outcome.aborted and outcome.accepted == 1
    assert any(kind == "fault" and error in msg for kind, msg in events(rig.log_path))
    last = read_log(rig.log_path).decode("/cts/point")[-1]
    assert (last["run"], last["index"], last["decision"]) == ("R1", 2, "aborted")
    assert "--resume" in last["reason"] and last["note"] == ""
    # Nothing sent after the failure (it struck before or during the move into point 2).
    assert moves(rig.log_path) in ([("R1", 1)], [("R1", 1), ("R1", 2)])
    if device_hears_estop:  # the host e-stopped the movers on the real-time path
        model = rig.driver.link.device.model
        model.advance()
        assert model.state is State.ESTOP


class InterruptOnce:
    """Wraps a driver: the Nth status call raises KeyboardInterrupt, as Ctrl-C would."""

    def __init__(self, driver, at_call: int, times: int = 1) -> None:
        self._driver, self._at, self._left, self._calls = driver, at_call, times, 0

    def status(self):
        self._calls += 1
        if self._calls >= self._at and self._left > 0:
            self._left -= 1
            raise KeyboardInterrupt
        return self._driver.status()

    def __getattr__(self, name):
        return getattr(self._driver, name)


def test_ctrl_c_stops_motion_then_asks(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver = InterruptOnce(rig.driver, at_call=20)
    operator = ScriptedOperator(recoveries=["retry"])
    outcome = rig.run(operator)
    assert not outcome.aborted and outcome.accepted == POINTS
    assert any("Interrupted" in q for q in operator.asked)
    assert any(kind == "interrupt" for kind, _ in events(rig.log_path))
    assert ("R1", 1, "repeated") in decisions(rig.log_path)
    # A retry is not a repeat (issue 23 item 7): counted apart, in the log and the analysis.
    assert (outcome.retried, outcome.repeated) == (1, 0)
    retried = read_log(rig.log_path).decode("/cts/point")[0]
    assert retried["retry"] is True
    # It says who interrupted, during which leg, and where the movers stopped (item 2).
    assert re.fullmatch(
        r"retried after: Ctrl-C by script during the (approach|point) leg to R1 point 1: the "
        r"movers stopped at x -?[\d.]+ y -?[\d.]+ mm alpha -?[\d.]+ deg",
        retried["reason"],
    )
    from campaign.analysis import load, summarize
    from campaign.analysis.tables import counts_table

    counts = summarize(load([rig.log_path], plan=False)).counts
    assert (counts.retried, counts.repeated, counts.accepted) == (1, 0, POINTS)
    rows = dict(counts_table(summarize(load([rig.log_path], plan=False))).rows)
    assert rows["retried attempts (after a fault, Ctrl-C or refusal)"] == "1"
    assert rows["repeated attempts (the operator's)"] == "0"


def test_an_operator_repeat_is_a_repeat_and_not_a_retry(tmp_path):
    rig = sim_session(tmp_path)
    outcome = rig.run(ScriptedOperator(reviews=["r"]))
    assert (outcome.repeated, outcome.retried, outcome.accepted) == (1, 0, POINTS)
    assert read_log(rig.log_path).decode("/cts/point")[0]["retry"] is False
    from campaign.analysis import load, summarize

    counts = summarize(load([rig.log_path], plan=False)).counts
    assert (counts.repeated, counts.retried) == (1, 0)


class InterruptingOperator(ScriptedOperator):
    def recover(self, problem):
        raise KeyboardInterrupt  # the second Ctrl-C, at the question


def test_second_ctrl_c_aborts_cleanly_with_the_log_finished(tmp_path):
    rig = sim_session(tmp_path)
    rig.driver = InterruptOnce(rig.driver, at_call=20)
    outcome = rig.run(InterruptingOperator())
    assert outcome.aborted and "second Ctrl-C" in outcome.reason
    raw = read_log(rig.log_path)
    assert raw.complete
    assert decisions(rig.log_path) == [("R1", 1, "aborted")]
    assert not rig.driver.status().moving


def test_a_ctrl_c_whose_stop_is_answered_stale_is_reported_as_out_of_step(tmp_path):
    """Issue 24 #13: not "Interrupted: the movers are stopped" but what it is; the driver
    is latched (nothing more can be sent), so the campaign stops there."""
    from drivers.messages import Nak, Op, Reply

    rig = sim_session(tmp_path)
    device = rig.driver.link.device
    original = device.handle

    def handle(seq, command, connection=0):
        if command.op is Op.STOP:
            return Reply(nak=Nak.STALE)
        return original(seq, command, connection)

    device.handle = handle
    rig.driver = InterruptOnce(rig.driver, at_call=20)
    operator = ScriptedOperator(recoveries=["retry"])
    outcome = rig.run(operator)
    assert outcome.aborted
    assert not any("Interrupted: the movers are stopped" in q for q in operator.asked)
    faults = [message for kind, message in events(rig.log_path) if kind == "fault"]
    assert faults and "the stop failed" in faults[0] and "sequence out of step" in faults[0]
    assert device.model.state is State.ESTOP  # the STOP was not taken: the e-stop was sent


def test_a_run_request_and_a_session_take_their_arguments_by_name_only():
    """Three of a RunRequest's fields are safety flags (yes, skip_unsafe,
    yes_on_real_hardware): a misplaced positional argument must not set one."""
    from pathlib import Path

    from campaign.runner import RunRequest, Session

    with pytest.raises(TypeError):
        RunRequest(Path("m.yaml"), None, "sim:inf", None, AutoOperator(), True)
    request = RunRequest(
        matrix=Path("m.yaml"), rig=None, driver="sim:inf", log=None, operator=AutoOperator()
    )
    assert (request.yes, request.skip_unsafe, request.yes_on_real_hardware) == (False, False, False)
    with pytest.raises(TypeError):
        Session(None, None, None, None, None, None, None)


# --- run control: pause, skip ahead, go to a point (issue 23 item 15) ------------------


class CheckedGate(MoveGate):
    """The shared gate, recording every leg it was asked about and its verdict."""

    def __init__(self, rig):
        super().__init__(rig)
        self.asked = {}

    def check(self, start, end, theta_deg):
        verdict = super().check(start, end, theta_deg)
        self.asked[(tuple(start), tuple(end), theta_deg)] = verdict.ok
        return verdict


def run_with_gate(rig, operator):
    gate = CheckedGate(rig.inputs.rig)
    return rig.run(operator, gate=gate), gate


def every_leg_was_checked(log_path, gate):
    """Every leg the runner commanded was asked of the gate right before, and allowed."""
    for c in read_log(log_path).decode("/cts/command"):
        start = tuple(c[f"from_{a}_steps"] for a in ("dx", "dyf", "dym"))
        end = tuple(c[f"{a}_steps"] for a in ("dx", "dyf", "dym"))
        assert any(k[:2] == (start, end) and ok for k, ok in gate.asked.items()), c


def test_pause_at_the_decision_prompt_holds_the_rig_then_goes_on(tmp_path):
    rig = sim_session(tmp_path)
    display = QuietDisplay()
    nowhere = RunCommand(Control.GO_TO, target=("R9", 1))  # changes nothing
    operator = ScriptedOperator(reviews=[nowhere, RunCommand(Control.PAUSE), "a"])
    outcome = rig.run(operator, display)
    assert not outcome.aborted and outcome.accepted == POINTS
    assert "  There is no R9 point 1 in this campaign." in display.messages
    kinds = [k for k, _ in events(rig.log_path)]
    assert kinds[kinds.index("pause") + 1] == "resume"
    pause = dict(events(rig.log_path))["pause"]
    assert pause.startswith("paused by script at R1 point 1: the rig holds at x 10.0")
    assert any(q.startswith("Paused at R1 point 1.") for q in operator.asked)
    assert decisions(rig.log_path)[0] == ("R1", 1, "accepted")  # asked again, then decided


def test_skip_ahead_skips_the_next_point_before_it_is_moved_to(tmp_path):
    rig = sim_session(tmp_path)
    skip = RunCommand(Control.SKIP_AHEAD, reason="the pylon looks too close")
    outcome, gate = run_with_gate(rig, ScriptedOperator(reviews=[skip, "a"]))
    assert (outcome.accepted, outcome.skipped) == (POINTS - 1, 1)
    assert decisions(rig.log_path)[:3] == [
        ("R1", 2, "skipped"),  # decided at R1 point 1's prompt, before R1 point 1's own
        ("R1", 1, "accepted"),
        ("R1", 3, "accepted"),
    ]
    skipped = read_log(rig.log_path).decode("/cts/point")[0]
    assert skipped["reason"] == "the pylon looks too close (at R1 point 1, before it was moved to)"
    assert skipped["measured"] is None
    assert ("R1", 2) not in moves(rig.log_path)  # never moved to
    every_leg_was_checked(rig.log_path, gate)


def test_skip_ahead_typed_while_settling_takes_the_next_point(tmp_path):
    rig = sim_session(tmp_path)
    operator = ScriptedOperator(polls=[RunCommand(Control.SKIP_AHEAD)])
    outcome = rig.run(operator)
    assert (outcome.accepted, outcome.skipped) == (POINTS - 1, 1)
    skipped = read_log(rig.log_path).decode("/cts/point")[0]
    assert (skipped["run"], skipped["index"], skipped["decision"]) == ("R1", 2, "skipped")
    assert skipped["reason"] == "skipped ahead by script (at R1 point 1, before it was moved to)"


def test_go_to_a_point_then_the_points_jumped_over_each_leg_checked(tmp_path):
    rig = sim_session(tmp_path)
    operator = ScriptedOperator(reviews=[RunCommand(Control.GO_TO, target=("R2", 2)), "a"])
    outcome, gate = run_with_gate(rig, operator)
    assert not outcome.aborted and outcome.accepted == POINTS
    assert [(r, i) for r, i, _ in decisions(rig.log_path)] == [
        ("R1", 1),
        ("R2", 2),
        ("R1", 2),
        ("R1", 3),
        ("R2", 1),
    ]
    # Each change of run sets its tunnel (and its sting tip) again.
    conditions = [c["run"] for c in read_log(rig.log_path).decode("/cts/conditions")]
    assert conditions == ["R1", "R2", "R1", "R2"]
    every_leg_was_checked(rig.log_path, gate)
    go = dict(events(rig.log_path))["go-to"]
    assert go == "script at R1 point 1: R2 point 2 next"


def test_go_back_to_an_accepted_point_from_the_last_one_measures_it_again(tmp_path):
    """From the last point's prompt, back to R1 point 2 (accepted): it is measured again,
    its attempts counting on, and the route is made again before the last move to park
    (the point visited, then the rig parks once)."""
    rig = sim_session(tmp_path)
    back = RunCommand(Control.GO_TO, target=("R1", 2))
    outcome = rig.run(ScriptedOperator(reviews=["a", "a", "a", "a", back, "a"]))
    assert outcome.accepted == POINTS + 1
    assert [(r, i) for r, i, _ in decisions(rig.log_path)][-2:] == [("R2", 2), ("R1", 2)]
    assert read_log(rig.log_path).decode("/cts/point")[-1]["attempt"] == 2
    purposes = [c["purpose"] for c in read_log(rig.log_path).decode("/cts/command")]
    assert purposes.count("park") == 1 and purposes[-1] == "park"

"""The plan is the program: the legs `cts plan` shows are the legs `cts run` commands, and
every leg (approach legs and re-routes included) is checked before anything moves."""

import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from route_reference import expected_legs, plan_legs
from runner_support import QuietDisplay, ScriptedOperator, unattended

from campaign.cli import main
from campaign.log.reader import read_log
from campaign.planning import park_steps, plan_matrix
from campaign.planning.approach import Approach
from campaign.planning.inputs import open_inputs
from campaign.planning.route import Stops, plan_route
from campaign.runner.session import RunOptions, Session
from cts_core.clearance import store_vertices
from cts_core.gate import MoveGate
from cts_core.kinematics import inverse
from cts_core.scene import scene_for
from drivers.host import HostDriver
from drivers.sim.faults import StallAt
from drivers.sim.local import sim_link
from drivers.sim.model import SimParams
from schemas.rig import load_rig

EXAMPLES = Path(__file__).parent.parent / "examples"
RIG_FILE = Path(__file__).parent.parent / "schemas" / "rigs" / "ttp.yaml"
TTP = load_rig("ttp")


def cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return info.value.code or 0, out, err


def commanded(log: Path):
    """The log's /cts/command legs: (purpose, point or None, from steps, end steps)."""
    legs = []
    for c in read_log(log).decode("/cts/command"):
        key = None if c["purpose"] in ("park", "theta-change") else (c["run"], c["index"])
        start = (c["from_dx_steps"], c["from_dyf_steps"], c["from_dym_steps"])
        legs.append((c["purpose"], key, start, (c["dx_steps"], c["dyf_steps"], c["dym_steps"])))
    return legs


def planned(plan_json):
    """The plan's legs in route order, with their start steps (from_steps)."""
    legs = []
    for p in plan_json["points"]:
        for leg in p["legs"]:
            legs.append((leg["seq"], leg["purpose"], (p["run"], p["index"]), leg))
    legs += [(leg["seq"], leg["purpose"], None, leg) for leg in plan_json["legs"]]
    return [
        (
            purpose,
            key,
            tuple(leg["from_steps"]),
            (leg["dx_steps"], leg["dyf_steps"], leg["dym_steps"]),
        )
        for _, purpose, key, leg in sorted(legs, key=lambda item: item[0])
    ]


# The runner's potentiometer sampling in the tests that walk whole campaigns in process:
# the legs it commands do not depend on it, and at the default 50 Hz of rig time most of
# such a test's time is spent sampling (one CLI case keeps the default).
SAMPLE_HZ = 5.0
APPROACH = {"positive": 1, "negative": -1, "off": 0}


def plan_then_run(
    capsys, matrix: Path, log: Path, order: str = "as-written", approach: str = "positive"
):
    """The plan's JSON (`cts plan`) and the commands of the same campaign run in process as
    `cts run --driver sim:inf --yes --skip-unsafe` does (None when the run was refused)."""
    from campaign.errors import SafetyRefusal
    from campaign.runner import run_campaign

    plan = plan_json(capsys, matrix, "--order", order, "--approach", approach)
    options = RunOptions(sample_hz=SAMPLE_HZ, approach=Approach(APPROACH[approach]))
    request = unattended(matrix, log, skip_unsafe=True, order=order, options=options)
    if plan["park_problems"]:  # an unsafe move to park cannot be skipped: nothing starts
        with pytest.raises(SafetyRefusal, match="to park"):
            run_campaign(request)
        assert not log.exists()
        return plan, None
    run_campaign(request)
    capsys.readouterr()
    return plan, commanded(log)


def plan_json(capsys, matrix: Path, *options: str):
    code, out, err = cli(capsys, "plan", str(matrix), "--format", "json", *options)
    assert code in (0, 3), err
    return json.loads(out)


def assert_the_examples_legs(plan, commands, name):
    legs = planned(plan)
    assert commands == legs
    # Every kind of leg the examples need is there, and checked.
    assert {"approach", "point", "park"} <= {p for p, *_ in legs}
    if name == "store-separation.yaml":
        assert "theta-change" in {p for p, *_ in legs}
    for p in plan["points"]:
        assert all(leg["min_clearance_mm"] >= 3.0 for leg in p["legs"])


@pytest.mark.long_running
@pytest.mark.parametrize("name", ["quick-demo.yaml", "store-separation.yaml"])
@pytest.mark.parametrize("order", ["as-written", "shortest"])
def test_the_run_commands_exactly_the_plans_legs_for_the_examples(tmp_path, capsys, name, order):
    plan, commands = plan_then_run(capsys, EXAMPLES / name, tmp_path / "log.mcap", order)
    assert_the_examples_legs(plan, commands, name)


def test_the_cts_run_command_commands_exactly_the_plans_legs(tmp_path, capsys):
    """The one whole-CLI case: `cts plan` against `cts run`, every option as a user gives it."""
    matrix, log = EXAMPLES / "quick-demo.yaml", tmp_path / "log.mcap"
    plan = plan_json(capsys, matrix, "--order", "shortest")
    unattended = ("--driver", "sim:inf", "--yes", "--log", str(log))
    code, _, err = cli(capsys, "run", str(matrix), *unattended, "--order", "shortest")
    assert code == 0, err
    assert_the_examples_legs(plan, commanded(log), "quick-demo.yaml")


def test_the_plans_legs_follow_the_documented_rules(capsys):
    code, out, _ = cli(capsys, "plan", str(EXAMPLES / "store-separation.yaml"), "--format", "json")
    assert code == 0
    plan = json.loads(out)
    ok = [p for p in plan["points"] if p["status"] == "ok"]
    expected = expected_legs(TTP, ok)
    legs = plan_legs(plan)
    assert [leg[:3] for leg in legs] == [leg[:3] for leg in expected]
    assert [leg[3] for leg in legs] == pytest.approx([leg[3] for leg in expected])


XS = st.sampled_from([0.0, 10.0, 20.0, 30.0, 40.0, 60.0])
# -100 mm at alpha 0 is the Y strokes' lower end: no room below for the positive approach.
YS = st.sampled_from([-5.0, -10.0, -20.0, -40.0, -60.0, -100.0])
ALPHAS = st.sampled_from([-1.0, 0.0, 1.0, 2.0])
THETAS = st.sampled_from([0, 2, 4])


@st.composite
def matrices(draw):
    runs = []
    csv_rows = None
    for r in range(draw(st.integers(1, 3))):
        theta = draw(THETAS)
        repeat = draw(st.integers(1, 2))
        kind = draw(st.sampled_from(["points", "grid", "csv"]))
        if kind == "points":
            pts = draw(st.lists(st.tuples(XS, YS, ALPHAS), min_size=1, max_size=4))
            # Before some points, a waypoint moved through (issue 23 item 16).
            via = draw(
                st.lists(st.none() | st.tuples(XS, YS), min_size=len(pts), max_size=len(pts))
            )
            items = []
            for (x, y, a), w in zip(pts, via, strict=True):
                if w is not None:
                    items.append(
                        f"      - {{waypoint: {{x_mm: {w[0]}, y_mm: {w[1]}, alpha_deg: {theta}}}}}"
                    )
                items.append(f"      - {{x_mm: {x}, y_mm: {y}, alpha_deg: {a + theta}}}")
            body = "\n".join(items)
        elif kind == "grid":
            xs = sorted(set(draw(st.lists(XS, min_size=1, max_size=2))))
            ys = sorted(set(draw(st.lists(YS, min_size=1, max_size=2))))
            body = f"      - grid: {{x_mm: {xs}, y_mm: {ys}, alpha_deg: {theta}}}"
        else:
            csv_rows = draw(st.lists(st.tuples(XS, YS, ALPHAS), min_size=1, max_size=4))
            body = "      - csv: traj.csv"
        # A wide tolerance: no point is repeated for being out of it (a repeat under --yes
        # is a departure from the plan, tested elsewhere), whatever the backlash does.
        runs.append(
            f"  - id: R{r}\n    mach: 0.8\n    pressure_bar: 1.0\n    theta_deg: {theta}\n"
            f"    settle_s: 0.1\n    repeat: {repeat}\n"
            f"    tolerance: {{position_mm: 1.0, alpha_deg: 0.5}}\n    points:\n{body}\n"
        )
    return "campaign: generated\nruns:\n" + "".join(runs), csv_rows


UNSAFE_PARK = """\
campaign: generated
runs:
  - id: R0
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 40.0, y_mm: -5.0, alpha_deg: 1.0}
  - id: R1
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 4
    repeat: 2
    points:
      - {x_mm: 40.0, y_mm: -20.0, alpha_deg: 5.0}
      - {x_mm: 0.0, y_mm: -5.0, alpha_deg: 5.0}
      - {x_mm: 60.0, y_mm: -40.0, alpha_deg: 3.0}
      - {x_mm: 60.0, y_mm: -60.0, alpha_deg: 3.0}
"""


AT_STROKE_END = """\
campaign: generated
runs:
  - id: R0
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    repeat: 2
    tolerance: {position_mm: 1.0, alpha_deg: 0.5}
    points:
      - {x_mm: 20.0, y_mm: -100.0, alpha_deg: 0.0}
      - {x_mm: 0.0, y_mm: -5.0, alpha_deg: 1.0}
"""


THROUGH_A_WAYPOINT = """\
campaign: generated
runs:
  - id: R0
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    repeat: 2
    tolerance: {position_mm: 1.0, alpha_deg: 0.5}
    points:
      - {x_mm: -40, y_mm: -5, alpha_deg: 0}
      - {waypoint: {x_mm: 40.0, y_mm: -17.5, alpha_deg: 0.0}}
      - {x_mm: 120, y_mm: 10, alpha_deg: 0}
"""


# capsys is read (and so emptied) on every call: sharing it between examples is harmless.
# Each example is a whole campaign: a dozen here, more in CI.
@pytest.mark.long_running
@settings(
    max_examples=60 if os.environ.get("CI") else 12,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    matrices(),
    st.sampled_from(["as-written", "shortest"]),
    st.sampled_from(["positive", "negative", "off"]),
)
# Found by the search: a route whose move to park passes within the margin of the pylon
# (the run is refused whole, nothing starts).
@example((UNSAFE_PARK, None), "shortest", "off")
# A point at the Y strokes' lower end, repeated: approached from above, every pass.
@example((AT_STROKE_END, None), "shortest", "positive")
# Round the pylon through a waypoint (the detour its refusal proposes), repeated.
@example((THROUGH_A_WAYPOINT, None), "as-written", "positive")
def test_the_run_commands_exactly_the_plans_legs_for_any_matrix(
    tmp_path_factory, capsys, generated, order, approach
):
    text, csv_rows = generated
    folder = tmp_path_factory.mktemp("route")
    (folder / "m.yaml").write_text(text)
    if csv_rows is not None:
        lines = [f"{x},{y},{a}" for x, y, a in csv_rows]
        (folder / "traj.csv").write_text("x_mm,y_mm,alpha_deg\n" + "\n".join(lines) + "\n")
    plan, commands = plan_then_run(capsys, folder / "m.yaml", folder / "log.mcap", order, approach)
    # --order shortest is never worse than the written order, counting every leg.
    assert plan["total_move_s"] <= plan["written_order_move_s"] + 1e-9
    if commands is None:
        return
    assert commands == planned(plan)
    # With the approach on, every mover makes its last move of a point in its direction:
    # the written one, unless the plan says the written side has no room (a stroke's end).
    sign = APPROACH[approach]
    sides = {(p["run"], p["index"]): p["approach"] for p in plan["points"]}
    for purpose, key, start, end in commands:
        if purpose == "point" and sign:
            side = [sides[key][axis] for axis in ("dx", "dyf", "dym")]
            assert all((e - s) * d >= 0 for s, e, d in zip(start, end, side, strict=True))
    for p in plan["points"]:
        if p["status"] == "ok" and sign:
            for axis, stroke in zip(("dx", "dyf", "dym"), TTP.axes, strict=True):
                room = stroke.stroke_mm.contains(p[f"{axis}_mm"] - sign * 0.5)
                assert p["approach"][axis] == (sign if room else -sign), (p, axis)


# --- unsafe approach legs and unsafe re-routes ---------------------------------------


def rig_with_part(folder: Path, name: str, polygon_mm: list[tuple[float, float]]) -> Path:
    """The ttp rig file with one more fixed part, a polygon called `name`."""
    corners = ", ".join(f"[{x}, {y}]" for x, y in polygon_mm)
    text = RIG_FILE.read_text().replace(
        "  parent:                         # ASSUMED: generic fuselage and pylon above the store\n",
        f"  parent:\n    - name: {name}\n      polygon_mm: [{corners}]\n",
    )
    path = folder / "rig.yaml"
    path.write_text(text)
    return path


def plate_rig(folder: Path, x_mm: float, y_mm: float, gap_mm: float) -> Path:
    """The ttp rig with a plate `gap_mm` below the store at pose (x_mm, y_mm, 0) at theta 0."""
    gate = MoveGate(TTP)
    m = inverse(x_mm, y_mm, 0.0, 0.0, TTP.geometry)
    steps = tuple(round(v * 200) for v in (m.dx_mm, m.dyf_mm, m.dym_mm))
    assert gate.check_positions([(steps, 0.0)])[0].ok
    store = store_vertices(scene_for(TTP), np.array([[x_mm, y_mm]]), np.array([0.0]))
    top = float(store[0, :, 1].min()) - gap_mm
    left, right = x_mm - 150, x_mm + 60
    return rig_with_part(
        folder, "test plate", [(left, top - 5), (right, top - 5), (right, top), (left, top)]
    )


ONE_POINT = """\
campaign: plate
runs:
  - id: P
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.1
    points:
      - {x_mm: 0, y_mm: -60, alpha_deg: 0}
"""


def test_an_unsafe_approach_leg_is_refused_before_anything_runs(tmp_path, capsys):
    # 3.25 mm below the store at the point: the point and the straight path down to it
    # keep the 3 mm margin; the approach waypoint, 0.5 mm lower on every mover, does not.
    rig = plate_rig(tmp_path, 0.0, -60.0, 3.25)
    matrix = tmp_path / "m.yaml"
    matrix.write_text(ONE_POINT)
    code, _, err = cli(capsys, "validate", str(matrix), "--rig", str(rig))
    assert code == 3 and "approach leg: end point: store" in err and "test plate" in err
    assert f"{matrix}:9:" in err  # at the point's own line
    code, out, _ = cli(capsys, "plan", str(matrix), "--rig", str(rig), "--format", "json")
    point = json.loads(out)["points"][0]
    assert code == 3 and point["status"] == "refused"
    assert point["reason"].startswith("approach leg:") and point["min_clearance_mm"] < 3.0
    # Without backlash compensation the same matrix is safe: the approach leg was the only
    # unsafe move.
    code, _, err = cli(capsys, "validate", str(matrix), "--rig", str(rig), "--approach", "off")
    assert code == 0, err
    log = tmp_path / "run.mcap"
    code, _, err = cli(
        capsys,
        "run",
        str(matrix),
        "--rig",
        str(rig),
        "--driver",
        "sim:inf",
        "--yes",
        "--log",
        str(log),
    )
    assert code == 3 and "approach leg" in err and not log.exists()


# Level with park (dyf = dym = -10 mm): the first approach backs off dx only.
REPEATED = ONE_POINT.replace("y_mm: -60", "y_mm: -10")


def session(tmp_path, rig_path, text, params=None, reviews=(), recoveries=()):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(text)
    inputs = open_inputs(matrix, str(rig_path))
    driver = HostDriver(
        sim_link(inputs.rig, math.inf, params or SimParams(initial_mm=inputs.rig.park_mm)),
        inputs.rig,
    )
    driver.connect()
    operator = ScriptedOperator(reviews=list(reviews), recoveries=list(recoveries))
    return inputs, driver, operator


def run_session(inputs, driver, operator, log, done=None, attempts=None):
    from campaign.log.writer import LogWriter

    plan = plan_matrix(inputs.matrix, inputs.rig)
    with LogWriter(log) as writer:
        s = Session(
            inputs=inputs,
            plan=plan,
            driver=driver,
            log=writer,
            operator=operator,
            display=QuietDisplay(),
            options=RunOptions(),
            done=done,
            attempts=attempts,
        )
        return plan, s.run()


def test_a_repeat_reroutes_and_its_backoff_leg_is_checked(tmp_path):
    # Level with park, the first approach backs off dx only: the store keeps its height
    # above a plate 3.25 mm below. A repeat backs every mover off, 0.5 mm down towards it.
    rig = plate_rig(tmp_path, 0.0, -10.0, 3.25)
    inputs, driver, operator = session(tmp_path, rig, REPEATED, reviews=["r"], recoveries=["skip"])
    log = tmp_path / "log.mcap"
    plan, outcome = run_session(inputs, driver, operator, log)
    assert plan.safe and outcome.skipped == 1 and outcome.repeated == 1
    legs = commanded(log)
    assert [p for p, *_ in legs] == ["approach", "point", "park"]  # no backoff was sent
    events = [e["message"] for e in read_log(log).decode("/cts/event")]
    assert any("backoff leg: end point: store" in m and "test plate" in m for m in events)
    decisions = [d["decision"] for d in read_log(log).decode("/cts/point")]
    assert decisions == ["repeated", "skipped"]
    driver.close()


def test_a_retry_after_a_fault_reroutes_from_where_the_movers_stopped(tmp_path):
    inputs, driver, operator = session(tmp_path, RIG_FILE, REPEATED, recoveries=["retry"])
    driver.link.device.model.inject(StallAt("dx", 0.5))
    log = tmp_path / "log.mcap"
    _, outcome = run_session(inputs, driver, operator, log)
    assert outcome.accepted == 1
    legs = commanded(log)
    # The stall cut the approach short; the retry starts from where the movers stopped
    # (not from park, where the plan began), backs every mover off, and goes on.
    assert legs[0][0] == "approach" and legs[1][0] == "backoff"
    stopped = legs[1][2]
    assert stopped != legs[0][2] and stopped != legs[0][3]
    commands = read_log(log).decode("/cts/command")
    assert commands[0]["outcome"] == "interrupted" and commands[0]["move_s"] > 0
    point = read_log(log).decode("/cts/point")
    # The interrupted attempt records what it really moved, on both clocks.
    assert point[0]["decision"] == "repeated" and point[0]["move_s"] == pytest.approx(
        commands[0]["move_s"]
    )
    driver.close()


def test_a_resume_reroutes_from_where_the_rig_is_and_checks_it(tmp_path):
    rig = plate_rig(tmp_path, 0.0, -10.0, 3.25)
    inputs, driver, operator = session(tmp_path, rig, REPEATED, reviews=["b"])
    first = tmp_path / "first.mcap"
    _, outcome = run_session(inputs, driver, operator, first)
    assert outcome.aborted
    # The point was aborted at the pose: resuming attempts it again from there, which
    # backs every mover off towards the plate. The new route is refused before any motion.
    before = read_log(first).decode("/cts/command")
    second = tmp_path / "second.mcap"
    _, outcome = run_session(inputs, driver, ScriptedOperator(), second, attempts={("P", 1): 1})
    assert outcome.refused and "backoff leg" in outcome.reason
    assert read_log(second).decode("/cts/command") == []
    assert len(before) == 2
    driver.close()


def test_time_on_two_clocks_is_recorded_per_leg_and_per_point(tmp_path):
    # sim:10: the rig's clock runs ten times the host's; a point near park (19 s of moves).
    near = ONE_POINT.replace("x_mm: 0, y_mm: -60", "x_mm: 230, y_mm: -20")
    inputs, _, operator = session(tmp_path, RIG_FILE, near)
    driver = HostDriver(sim_link(inputs.rig, 10.0, SimParams(initial_mm=TTP.park_mm)), inputs.rig)
    driver.connect()
    log = tmp_path / "log.mcap"
    plan, outcome = run_session(inputs, driver, operator, log)
    driver.close()
    assert outcome.accepted == 1
    commands = read_log(log).decode("/cts/command")
    for c, leg in zip(commands, plan.route.legs, strict=True):
        assert c["planned_move_s"] == pytest.approx(leg.move_s)
        assert c["move_s"] == pytest.approx(leg.move_s, abs=0.1)  # one 50 Hz sample late at most
        # The host's clock: never less than the rig's time scaled back; more under load
        # (a busy machine delays the host's polling), so only bounded generously above.
        assert c["move_s"] / 10 * 0.9 - 0.02 <= c["wall_s"] <= c["move_s"] / 10 + 2.0
    point = read_log(log).decode("/cts/point")[0]
    assert point["move_s"] == pytest.approx(sum(c["move_s"] for c in commands[:-1]))
    assert point["wall_s"] >= (point["move_s"] + point["settle_s"]) / 10 * 0.9


def test_a_refused_point_is_never_moved_to_and_the_next_leg_starts_from_the_last_kept():
    # The middle point turns the store's nose into the lower wall (nose down, low).
    poses = [(0.0, -20.0, 0.0), (100.0, -98.0, -16.0), (60.0, -20.0, 0.0)]
    targets = [
        [(m := inverse(x, y, a, 0.0, TTP.geometry)).dx_mm, m.dyf_mm, m.dym_mm] for x, y, a in poses
    ]
    keys = [("R", 1), ("R", 2), ("R", 3)]
    stops = Stops.build(keys, [0.0] * 3, targets, [True, True, True])
    route = plan_route(stops, TTP, Approach(), park_steps(TTP), None, MoveGate(TTP))
    assert list(route.refused) == [("R", 2)]
    assert route.refused[("R", 2)].reason.startswith("point leg: end point: store")
    assert "lower wall" in route.refused[("R", 2)].reason
    assert ("R", 2) not in route.by_point
    first, third = route.by_point[("R", 1)], route.by_point[("R", 3)]
    assert third[0].start_steps == first[-1].end_steps  # straight on from the last kept point
    assert all(leg.ok for leg in route.legs) and route.legs[-1].purpose == "park"


def test_a_point_refused_beforehand_is_never_checked():
    gate = MoveGate(TTP)
    stops = Stops.build(
        [("R", 1), ("R", 2)], [0.0, 0.0], [[0.0, 0.0, 0.0], [400.0, 0.0, 0.0]], [True, False]
    )
    route = plan_route(stops, TTP, Approach(), park_steps(TTP), None, gate)
    assert not route.refused and ("R", 2) not in route.by_point
    assert all(leg.end_steps[0] != 80_000 for leg in route.legs)  # 400 mm was never a key
    assert all(key[1][0] != 80_000 for key in gate._known)


def test_after_a_resume_the_banner_counts_only_what_is_left_and_it_is_what_happens(
    tmp_path, capsys
):
    from runner_support import MATRIX, write_matrix

    from campaign.errors import RunFailed
    from campaign.runner.start import RunRequest, run_campaign

    matrix = write_matrix(tmp_path, MATRIX)  # 5 points, two thetas
    first, second = tmp_path / "first.mcap", tmp_path / "second.mcap"
    with pytest.raises(RunFailed):  # aborted at the third point's review
        run_campaign(
            RunRequest(
                matrix=matrix,
                rig=None,
                driver="sim:inf",
                log=first,
                operator=ScriptedOperator(reviews=["a", "a", "b"]),
                yes=True,
            )
        )
    capsys.readouterr()
    run_campaign(unattended(matrix, second, resume=first))
    out = capsys.readouterr().out
    banner = next(line for line in out.splitlines() if line.startswith("Campaign "))
    assert "3 of 5 points to do" in banner
    # The rig's share of the time to go (the tunnel's is on top: the rig file's times).
    moving, settling = re.search(
        r"to go \(not waited for\) \((.*) moving, (.*) settling", banner
    ).groups()
    shown_s = sum(
        float(v) * {"min": 60, "s": 1}[u]
        for v, u in re.findall(r"([\d.]+) (min|s)\b", f"{moving} {settling}")
    )
    commands = read_log(second).decode("/cts/command")
    points = read_log(second).decode("/cts/point")
    happened_s = sum(c["move_s"] for c in commands) + sum(p["settle_s"] for p in points)
    whole_plan = plan_matrix(open_inputs(matrix, None).matrix, TTP).total_s
    assert shown_s == pytest.approx(happened_s, abs=0.05 if shown_s < 60 else 0.5)
    assert shown_s < whole_plan - 1.0  # not the whole entry's time


TWO_POINTS = """\
campaign: block
runs:
  - id: P
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.1
    points:
      - {x_mm: 0, y_mm: -10, alpha_deg: 0}
      - {x_mm: 0, y_mm: -60, alpha_deg: 0}
      - {x_mm: 0, y_mm: -10, alpha_deg: 0}
"""


def test_a_point_the_reroute_refuses_is_put_to_the_operator_never_skipped_silently(tmp_path):
    # A block that the straight way from park down to the second point crosses, but the
    # planned way (level to the first point, straight down, up and back level) does not.
    rig = rig_with_part(tmp_path, "test block", [(250, -40), (270, -40), (270, -30), (250, -30)])
    inputs, driver, operator = session(tmp_path, rig, TWO_POINTS, recoveries=["skip", "skip"])
    driver.link.device.model.inject(StallAt("dx", 0.02))  # the first leg stops near park
    log = tmp_path / "log.mcap"
    plan, _ = run_session(inputs, driver, operator, log)
    assert plan.safe
    decisions = read_log(log).decode("/cts/point")
    assert [(d["index"], d["decision"]) for d in decisions[:2]] == [(1, "skipped"), (2, "skipped")]
    assert decisions[1]["reason"].startswith(
        "the move to P point 2 was refused (approach leg: path hits test block"
    )
    # Nothing moved towards the refused point: the stalled leg, then the third point.
    commands = read_log(log).decode("/cts/command")
    assert all(c["index"] != 2 for c in commands)
    assert any("MOVE REFUSED" in q for q in operator.asked)
    driver.close()


# --- a point at the end of a stroke (issue 23 item 17) --------------------------------

STROKE_END = """\
campaign: stroke-end
runs:
  - id: S
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.1
    repeat: 2
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - {x_mm: 0, y_mm: -100, alpha_deg: 0}
      - {x_mm: 20, y_mm: -99.8, alpha_deg: 0}
"""


def test_a_point_at_a_stroke_end_is_approached_from_the_side_with_room(tmp_path, capsys):
    # y -100 at alpha 0 is dyf = dym = -100 mm, the strokes' lower end: the positive
    # approach has no room below it, so those two movers arrive moving negative instead.
    matrix = tmp_path / "m.yaml"
    matrix.write_text(STROKE_END)
    code, out, err = cli(capsys, "plan", str(matrix), "--format", "json")
    assert code == 0, err
    plan = json.loads(out)
    assert [p["status"] for p in plan["points"]] == ["ok"] * 6
    low = [p for p in plan["points"] if p["y_mm"] < -99]
    for p in low:
        assert p["approach"] == {"dx": 1, "dyf": -1, "dym": -1}
        assert "dyf, dym approached moving negative" in p["approach_note"]
        point_leg = p["legs"][-1]
        assert point_leg["purpose"] == "point"
        # The nut never leaves the stroke: -100 mm is -20000 steps.
        assert point_leg["dyf_steps"] >= -20_000 and point_leg["dym_steps"] >= -20_000
    # Every other mover keeps the written side; the note is empty where nothing changed.
    assert all(p["approach"] == {"dx": 1, "dyf": 1, "dym": 1} for p in plan["points"][:1])
    assert plan["points"][0]["approach_note"] == ""
    # The legs are those the documented rules give, and what the run commands.
    ok = [p for p in plan["points"] if p["status"] == "ok"]
    expected = expected_legs(TTP, ok)
    assert [leg[:3] for leg in plan_legs(plan)] == [leg[:3] for leg in expected]
    _, commands = plan_then_run(capsys, matrix, tmp_path / "log.mcap")
    assert commands == planned(plan)
    for purpose, key, start, end in commands:
        if purpose != "point":
            continue
        want = next(p["approach"] for p in plan["points"] if (p["run"], p["index"]) == key)
        for axis, s, e in zip(("dx", "dyf", "dym"), start, end, strict=True):
            assert (e - s) * want[axis] >= 0, (key, axis)


def test_the_plan_table_says_which_movers_approach_from_the_other_side(tmp_path, capsys):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(STROKE_END)
    code, out, _ = cli(capsys, "plan", str(matrix))
    assert code == 0
    assert "S point 2: dyf, dym approached moving negative" in out


def test_a_point_no_approach_can_reach_is_still_refused(tmp_path, capsys):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(STROKE_END.replace("y_mm: -100,", "y_mm: -100.2,"))
    code, _, err = cli(capsys, "validate", str(matrix))
    assert code == 2 and "dyf_mm=-100.200 outside the fixed Y mover stroke" in err


# --- a waypoint item: the detour a refusal proposes, taken (issue 23 item 16) --------------

ROUND_THE_PYLON = """\
campaign: waypoint
runs:
  - id: W
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 0.1
    points:
      - {x_mm: -40, y_mm: -5, alpha_deg: 0}
      - {x_mm: 120, y_mm: 10, alpha_deg: 0}
"""


def test_a_waypoint_takes_the_detour_a_refusal_proposes_and_the_run_commands_the_plan(
    tmp_path, capsys
):
    matrix = tmp_path / "m.yaml"
    matrix.write_text(ROUND_THE_PYLON)
    code, out, _ = cli(capsys, "plan", str(matrix), "--format", "json")
    refused = json.loads(out)["points"][1]
    assert code == 3 and "parent pylon" in refused["reason"]
    item = re.search(r"put (\{waypoint: \{.*?\}\}) before this point in its run", refused["reason"])
    assert item, refused["reason"]
    # The engineer takes the proposal: the item, as proposed, before the refused point.
    matrix.write_text(
        ROUND_THE_PYLON.replace("      - {x_mm: 120", f"      - {item[1]}\n      - {{x_mm: 120")
    )
    code, _, err = cli(capsys, "validate", str(matrix))
    assert code == 0, err
    plan, commands = plan_then_run(capsys, matrix, tmp_path / "log.mcap")
    legs = planned(plan)
    assert commands == legs  # what is planned is what moves, the detour leg included
    into_second = [purpose for purpose, key, *_ in legs if key == ("W", 2)]
    assert into_second[0] == "detour" and into_second[-1] == "point"
    (detour,) = [leg for leg in plan["points"][1]["legs"] if leg["purpose"] == "detour"]
    assert detour["min_clearance_mm"] >= 3.0
    # Moved through, never measured or decided: two points, two decisions.
    assert len(plan["points"]) == 2
    decisions = read_log(tmp_path / "log.mcap").decode("/cts/point")
    assert [(d["index"], d["decision"]) for d in decisions] == [(1, "accepted"), (2, "accepted")]
    # The waypoint is where the proposal put it: the forward kinematics of the detour's end.
    x, y, alpha = (float(v) for v in re.findall(r"-?[\d.]+", item[1]))
    pose = re.search(
        r"detour through x=(-?[\d.]+) mm, y=(-?[\d.]+) mm, alpha=(-?[\d.]+) deg", refused["reason"]
    )
    assert (x, y, alpha) == pytest.approx(tuple(float(v) for v in pose.groups()), abs=0.06)


def test_a_repeat_at_a_point_behind_a_waypoint_backs_off_without_the_detour(tmp_path):
    text = ROUND_THE_PYLON.replace(
        "      - {x_mm: 120",
        "      - {waypoint: {x_mm: 120, y_mm: -30, alpha_deg: 0}}\n      - {x_mm: 120",
    )
    inputs, driver, operator = session(tmp_path, RIG_FILE, text, reviews=["a", "r", "a"])
    log = tmp_path / "log.mcap"
    plan, outcome = run_session(inputs, driver, operator, log)
    assert plan.safe and outcome.accepted == 2 and outcome.repeated == 1
    legs = [(c["purpose"], c["index"], c["attempt"]) for c in read_log(log).decode("/cts/command")]
    assert ("detour", 2, 1) in legs and ("backoff", 2, 2) in legs
    assert ("detour", 2, 2) not in legs  # the movers were at the point: nothing to go round
    driver.close()


def test_waypoints_are_checked_where_they_are_written(tmp_path, capsys):
    from schemas.expand import load_matrix
    from schemas.source import SourceError

    matrix = tmp_path / "m.yaml"
    matrix.write_text(ROUND_THE_PYLON + "      - {waypoint: {x_mm: 0, y_mm: -20, alpha_deg: 0}}\n")
    with pytest.raises(SourceError) as info:
        load_matrix(matrix)
    assert f"{matrix}:11:" in str(info.value) and "a waypoint leads to the point after it" in str(
        info.value
    )
    # A waypoint out of the workspace refuses its point, naming the waypoint's line.
    matrix.write_text(
        ROUND_THE_PYLON.replace(
            "      - {x_mm: 120",
            "      - {waypoint: {x_mm: 400, y_mm: 0, alpha_deg: 0}}\n      - {x_mm: 120",
        )
    )
    code, out, _ = cli(capsys, "plan", str(matrix), "--format", "json")
    point = json.loads(out)["points"][1]
    assert code == 3 and point["reason"].startswith(
        "its waypoint x_mm=400, y_mm=0, alpha_deg=0 (line 10): dx_mm="
    )
    # Before a grid, the waypoint leads to the grid's first point only.
    matrix.write_text(
        ROUND_THE_PYLON.replace(
            "      - {x_mm: 120, y_mm: 10, alpha_deg: 0}\n",
            "      - {waypoint: {x_mm: 0, y_mm: -20, alpha_deg: 0}}\n"
            "      - {grid: {x_mm: [0, 10], y_mm: -20, alpha_deg: 0}}\n",
        )
    )
    points = load_matrix(matrix).points
    assert [len(p.waypoints) for p in points] == [0, 1, 0]

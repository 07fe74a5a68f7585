"""The calibration's end-to-end targets, on the perturbed simulator against its truth.

Issue 16: a campaign's pose errors at least 10 times smaller once the calibrated rig file is
used. Issue 21: what the log then calls measured is where the model really is, within
0.02 mm RMS and 0.003 deg, and its verdicts the truth's (docs/calibration.md, "A campaign
before and after").

The procedure is the one an operator follows, in process on `sim:inf`: the campaign with the
rig file as assumed; `cts calibrate pots`; `cts calibrate plan-geometry` with the `instrument`
step; the plan visited by `cts run`, the simulated instrument reading the truth (its noise
0.02 mm / 0.005 deg); `cts calibrate geometry LOG.mcap`; the campaign again with the
calibrated rig file. The simulator's truth is the issue's: each potentiometer's gain 1 % off,
its offset 50 counts, its INL 0.05 % of the span, its noise 2 counts; every geometry
parameter and mover zero off by up to 2 mm, the sting tip by 0.2 deg.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from runner_support import QuietDisplay

from campaign.calibration.geometry import (
    GeometryRequest,
    PlanRequest,
    calibrate_geometry,
    plan_geometry,
)
from campaign.calibration.pots import PotsRequest, calibrate_pots
from campaign.daq import InstrumentFrame, instrument_reply, serve_tcp
from campaign.log.reader import read_log
from campaign.log.writer import LogWriter
from campaign.planning.inputs import open_inputs
from campaign.planning.plan import plan_matrix
from campaign.runner.operator import AutoOperator
from campaign.runner.session import RunOptions, Session
from drivers.sim.truth import SimTruth, targets_example
from drivers.uri import open_driver
from schemas.rig import load_rig

RIG = load_rig("ttp")
SIGMA = (0.02, 0.02, 0.005)  # the external instrument's noise: x, y (mm), alpha (deg)

# A small campaign at two sting tips, within 60 mm of park on every mover: the potentiometers'
# gain, 1 % off before the calibration, puts them 1 mm off the step counts 100 mm from where
# the movers were referenced (at park), and the runner e-stops that as a stall.
CAMPAIGN = """\
campaign: calibration-check
defaults:
  settle_s: 0.2
  tolerance: {position_mm: 5, alpha_deg: 1}  # every point accepted: the truth judges them
runs:
  - id: A
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 230, y_mm: -5, alpha_deg: 0.5}
      - {x_mm: 260, y_mm: -40, alpha_deg: 2}
      - {x_mm: 285, y_mm: 10, alpha_deg: -3}
  - id: B
    mach: 0.9
    pressure_bar: 1.0
    theta_deg: 4
    points:
      - {x_mm: 240, y_mm: -30, alpha_deg: 4}
      - {x_mm: 265, y_mm: -20, alpha_deg: 5}
"""


# The calibrated campaign's tolerance; it settles 0.5 s: 25 samples, the median of 13.
TIGHT = (
    ("settle_s: 0.2", "settle_s: 0.5"),
    ("position_mm: 5, alpha_deg: 1", "position_mm: 0.05, alpha_deg: 0.01"),
)


def issue_truth(seed: int = 16) -> SimTruth:
    """The issue's targets: the pots of `targets_example`, every geometry parameter and mover
    zero off by up to 2 mm (uniform, this seed), the sting tip by 0.2 deg."""
    rng = np.random.default_rng(seed)
    g = RIG.geometry
    e = rng.uniform(-2.0, 2.0, 9)
    geometry = replace(
        g,
        support_length_mm=g.support_length_mm + e[0],
        p02_offset_x_mm=g.p02_offset_x_mm + e[1],
        p02_offset_y_mm=g.p02_offset_y_mm + e[2],
        sting_sx_mm=g.sting_sx_mm + e[3],
        sting_sy_mm=g.sting_sy_mm + e[4],
        sting_tip_mm=g.sting_tip_mm + e[5],
        theta_offset_deg=g.theta_offset_deg + 0.2,
    )
    # The base: the truth stays the as-built rig's when the simulator is given a calibrated file.
    zero = (float(e[6]), float(e[7]), float(e[8]))
    return replace(targets_example(), geometry=geometry, zero_offset_mm=zero, base=RIG)


@dataclass
class Visit:
    """One point of a campaign: what the log says, and where the model really was."""

    commanded: tuple[float, float, float]  # /cts/point's commanded x_mm, y_mm, alpha_deg
    measured: tuple[float, float, float]  # its measured pose: what the potentiometers say
    true: tuple[float, float, float]  # /sim/true_pose at the point: where the model was
    verdict: object  # its in_tolerance: True, False or "undecided"
    tolerance: tuple[float, float]  # position mm, alpha deg


def run_on_truth(
    folder: Path, matrix: Path, rig: str | None, truth: SimTruth, sample_hz: float = 10.0
) -> list[Visit]:
    """The campaign of `matrix` on a simulator of this truth, powered up at park and
    referenced by the session (as `cts run --sim-truth` does), every point accepted; its
    points with the truth the log holds beside them (/sim/true_pose)."""
    folder.mkdir()
    inputs = open_inputs(matrix, rig)
    plan = plan_matrix(inputs.matrix, inputs.rig)
    assert not plan.refused
    driver = open_driver("sim:inf", inputs.rig, truth)  # where `cts run --sim-truth` builds it
    log_path = folder / "log.mcap"
    try:
        with LogWriter(log_path) as log:
            # 10 Hz is plenty for the stall check, and keeps the test fast; a measurement to
            # be judged at 0.05 mm takes the runner's 50 Hz.
            options = RunOptions(sample_hz=sample_hz)
            session = Session(
                inputs=inputs,
                plan=plan,
                driver=driver,
                log=log,
                operator=AutoOperator(simulator=True),
                display=QuietDisplay(),
                options=options,
            )
            outcome = session.run()
    finally:
        driver.close()
    assert outcome.accepted == len(plan.points) and not outcome.aborted
    raw = read_log(log_path)
    true = {
        (t["run"], t["index"], t["attempt"]): (t["x_mm"], t["y_mm"], t["alpha_deg"])
        for t in raw.decode("/sim/true_pose")
        if t["kind"] == "point"
    }
    tolerance = {(p.point.run, p.point.index): p.point for p in plan.points}
    visits = []
    for p in raw.decode("/cts/point"):
        if p["decision"] != "accepted":
            continue
        c, m = p["commanded"], p["measured"]
        point = tolerance[(p["run"], p["index"])]
        visits.append(
            Visit(
                (c["x_mm"], c["y_mm"], c["alpha_deg"]),
                (m["x_mm"], m["y_mm"], m["alpha_deg"]),
                true[(p["run"], p["index"], p["attempt"])],
                p["in_tolerance"],
                (point.tolerance_position_mm, point.tolerance_alpha_deg),
            )
        )
    return visits


def rms(rows: list[tuple[tuple[float, ...], tuple[float, ...]]]) -> tuple[float, float]:
    """RMS over the rows of a - b: the distance in the plane (mm) and alpha (deg)."""
    d = np.array([np.subtract(a, b) for a, b in rows])
    return float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))), float(
        np.sqrt(np.mean(d[:, 2] ** 2))
    )


def truly_in(v: Visit) -> bool:
    e = np.subtract(v.true, v.commanded)
    return bool(math.hypot(e[0], e[1]) <= v.tolerance[0] and abs(e[2]) <= v.tolerance[1])


def test_the_command_line_procedure_makes_the_log_say_where_the_model_is(tmp_path):
    """The procedure of docs/calibration.md on the issue's truth: the campaign with the rig
    file as assumed; `cts calibrate pots`; `plan-geometry` with the `instrument` step (the
    simulated instrument, over TCP here to spare a process a reading); the poses visited;
    `cts calibrate geometry LOG.mcap`; the campaign again, at 0.05 mm.

    Issue 16: the model's pose error at least 10 times smaller. Issue 21: the potentiometers'
    measured pose within 0.02 mm RMS and 0.003 deg of the truth, and at least 95 % of the
    verdicts the truth's (an undecided one counts against)."""
    truth = issue_truth()
    matrix = tmp_path / "campaign.yaml"
    matrix.write_text(CAMPAIGN)
    before = run_on_truth(tmp_path / "before", matrix, "ttp", truth)

    pots = calibrate_pots(
        PotsRequest(
            driver="sim:inf",
            truth=truth,
            samples=8,
            settle_s=0.1,
            out=tmp_path / "rig-pots.yaml",
            log=tmp_path / "pots.mcap",
        )
    )
    assert pots.written is not None
    frame = InstrumentFrame(noise_mm=SIGMA[0], noise_deg=SIGMA[2], seed=2026)
    server, where = serve_tcp(responder=lambda request: instrument_reply(request, frame))
    try:
        plan = plan_geometry(
            PlanRequest(
                rig=str(pots.written),
                count=16,
                per_axis=5,
                out=tmp_path / "poses.yaml",
                instrument_tcp=where,
            )
        )
        run_on_truth(tmp_path / "measure", tmp_path / "poses.yaml", None, truth)
    finally:
        server.shutdown()
        server.server_close()
    geometry = calibrate_geometry(
        GeometryRequest(
            [tmp_path / "measure" / "log.mcap"],
            rig=str(pots.written),
            out=tmp_path / "rig-cal.yaml",
            frame="model",  # the simulated instrument reads in the model frame here
        )
    )
    assert geometry.written is not None
    check = tmp_path / "check.yaml"
    check.write_text(CAMPAIGN.replace(*TIGHT[0]).replace(*TIGHT[1]))
    after = run_on_truth(tmp_path / "after", check, str(geometry.written), truth, 50.0)
    assert plan.held == ("p02_offset_x_mm", "p02_offset_y_mm")  # never seen in the model frame

    model_before = rms([(v.true, v.commanded) for v in before])
    model_after = rms([(v.true, v.commanded) for v in after])
    assert model_before[0] > 2.0 and model_before[1] > 0.2
    assert model_after[0] * 10 <= model_before[0] and model_after[1] * 10 <= model_before[1]
    measured = rms([(v.measured, v.true) for v in after])
    assert measured[0] < 0.02 and measured[1] < 0.003  # 0.0093 mm, 0.0016 deg measured
    agree = [v.verdict is truly_in(v) for v in after]
    assert sum(agree) >= 0.95 * len(agree)


# --- `--sim-truth` on `cts run`, `cts status` -------------------------------------------------

TRUTH_YAML = """\
rig: ttp
pots:
  all: {gain_error: 0.002, offset_counts: 50, noise_counts: 1}
"""


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    from campaign.cli import main

    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


def test_cts_run_takes_the_simulators_truth(tmp_path, capsys):
    """The pots 0.2 % off: 265 mm from park, where they were referenced, the campaign log's
    measured pose is half a millimetre off the commanded one (0.0 without the truth), out of
    the matrix's tolerance: --yes repeats each point once, then accepts it."""
    from runner_support import POINTS, write_matrix

    truth = tmp_path / "truth.yaml"
    truth.write_text(TRUTH_YAML)
    matrix, log = write_matrix(tmp_path), tmp_path / "run.mcap"
    code, _, err = run_cli(
        capsys,
        "run",
        str(matrix),
        "--driver",
        "sim:inf",
        "--yes",
        "--log",
        str(log),
        "--sim-truth",
        str(truth),
    )
    assert code == 0, err
    points = read_log(log).decode("/cts/point")
    assert [p["decision"] for p in points] == ["repeated", "accepted"] * POINTS
    assert not any(p["in_tolerance"] for p in points)
    assert max(abs(p["error"]["x_mm"]) for p in points) > 0.3


def test_cts_status_takes_the_simulators_truth(tmp_path, capsys):
    truth = tmp_path / "truth.yaml"
    truth.write_text(TRUTH_YAML)
    code, out, err = run_cli(
        capsys, "status", "--driver", "sim:inf", "--json", "--sim-truth", str(truth)
    )
    assert code == 0, err
    # Unreferenced at park (275 mm): the pot reads 50 counts and 0.2 % more than the file's line.
    expected = 275 * 1.002 + 50 / 180
    assert json.loads(out)["dx_pot_mm"] == pytest.approx(expected, abs=0.02)


@pytest.mark.parametrize(
    ("text", "driver", "message"),
    [
        (TRUTH_YAML, "serial:/dev/null", "--sim-truth is for the simulator only"),
        ("pots: {all: {gain: 1}}\n", "sim:inf", "unknown keys ['gain']"),
        ("rig: no-such-rig\n", "sim:inf", "no-such-rig"),
    ],
)
def test_a_truth_that_cannot_be_used_is_refused_before_anything_moves(
    tmp_path, capsys, text, driver, message
):
    truth = tmp_path / "truth.yaml"
    truth.write_text(text)
    from runner_support import write_matrix

    real = [] if driver.startswith("sim") else ["--yes-on-real-hardware"]  # past that check
    code, _, err = run_cli(
        capsys,
        "run",
        str(write_matrix(tmp_path)),
        "--driver",
        driver,
        "--yes",
        *real,
        "--log",
        str(tmp_path / "run.mcap"),
        "--sim-truth",
        str(truth),
    )
    assert code == 2 and message in err
    assert not (tmp_path / "run.mcap").exists()

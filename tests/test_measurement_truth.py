"""What the log calls measured is where the model really is (issue 21).

The potentiometers' linearity table and the one counts-to-mm conversion; the stated
uncertainty and the decision rule; the geometry fit in the instrument's own frame; the
simulator's truth in the log (`/sim/true_pose`) and in `cts analyze`; the banner of a
rig file whose calibration is ASSUMED.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from geometry_problem import TRACKER, random_fit, workspace_difference
from hypothesis import given, settings
from hypothesis import strategies as st

from campaign.calibration import pots as pots_module
from campaign.calibration.geometry import clear_candidates
from campaign.calibration.pots import PotsRequest, calibrate_pots
from campaign.cli import main
from campaign.log.reader import read_log
from cts_core.calibration import (
    fit_geometry,
    fit_problems,
    params_of,
    pose_model,
    to_frame,
)
from cts_core.pot import Linearity, PotCalibration
from cts_core.uncertainty import Verdict, decide, pose_uncertainty
from drivers.sim.truth import PotTransfer, PotTruth, SimTruth
from schemas.rig import load_rig
from schemas.source import SourceError

REPO = Path(__file__).resolve().parent.parent
RIG = load_rig("ttp")
TTP = (REPO / "schemas" / "rigs" / "ttp.yaml").read_text()


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


# --- the linearity table and the one conversion ---------------------------------------


@st.composite
def tables(draw):
    n = draw(st.integers(2, 40))
    start = draw(st.floats(0, 20000))
    steps = draw(st.lists(st.floats(50, 3000), min_size=n - 1, max_size=n - 1))
    counts = np.cumsum([start, *steps])
    inl = draw(st.lists(st.floats(-40, 40), min_size=n, max_size=n))
    try:
        return Linearity(tuple(counts), tuple(inl), 0.5, 30.0)
    except ValueError:  # too steep to be monotonic: refused, as the loader does
        return Linearity(tuple(counts), tuple(np.zeros(n)), 0.5, 30.0)


@settings(max_examples=100, deadline=None)
@given(tables(), st.floats(-80, 400), st.floats(100, 400) | st.floats(-400, -100))
def test_the_conversion_and_its_inverse_are_one_another_with_any_table(table, mm, gain):
    pot = PotCalibration(20000.0, gain, 16, table)
    assert pot.counts_to_mm(pot.mm_to_counts(mm)) == pytest.approx(mm, abs=1e-9)
    counts = pot.mm_to_counts(mm)
    assert pot.mm_to_counts(pot.counts_to_mm(counts)) == pytest.approx(counts, abs=1e-7)


def test_the_table_corrects_inside_and_holds_its_ends_outside():
    table = Linearity((1000.0, 2000.0, 3000.0, 4000.0), (5.0, -5.0, 5.0, -5.0), 0.5, 12.0)
    pot = PotCalibration(0.0, 10.0, 16, table)
    assert pot.counts_to_mm(2000.0) == pytest.approx((2000.0 + 5.0) / 10.0)
    assert pot.covers(2500.0) and not pot.covers(999.0) and not pot.covers(4001.0)
    assert table.inl_at(500.0) == 5.0 and table.inl_at(9000.0) == -5.0  # held, continuous
    assert PotCalibration(0.0, 10.0, 16).covers(2000.0) is False  # no table: nothing corrected


def _with_table(table: str, axis: str = "dx") -> str:
    old = {
        "dx": "pot: {counts_at_zero: 10000, counts_per_mm: 180, adc_bits: 16}",
    }[axis]
    return TTP.replace(old, old[:-1] + f", linearity: {table}}}", 1)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("{counts: [1000, 2000], inl_counts: [0]}", "2 knots in counts but 1 inl_counts"),
        ("{counts: [2000, 1000], inl_counts: [0, 0]}", "counts must increase strictly"),
        ("{counts: [1000, 1010, 1020], inl_counts: [0, 30, 0]}", "not monotonic"),
        ("{counts: [-5, 2000], inl_counts: [0, 0]}", "leave the 16-bit ADC's range"),
    ],
)
def test_a_table_that_cannot_be_used_is_refused_at_its_line(tmp_path, table, message):
    path = tmp_path / "rig.yaml"
    path.write_text(_with_table(table))
    with pytest.raises(SourceError) as info:
        load_rig(str(path))
    line = next(k for k, text in enumerate(path.read_text().splitlines(), 1) if "linearity" in text)
    assert message in str(info.value) and f"{path}:{line}:" in str(info.value)


# A table that shifts dx's reading by 200 counts (1.1 mm) everywhere: a conversion that left
# it out would be a millimetre off, which the runner takes for a stall.
BIG = "{counts: [0, 30000, 65535], inl_counts: [200, 200, 200], residual_counts: 0.5, uncorrected_counts: 300}"


def test_every_reading_goes_through_the_table(tmp_path, capsys):
    """The simulator without a truth is the rig file, table included: `cts status`, `cts
    run` (its samples, its measured pose, the stall check) and `cts park` read the pots
    through the same conversion, the firmware's referencing too."""
    rig = tmp_path / "rig.yaml"
    rig.write_text(_with_table(BIG))
    code, out, err = run_cli(capsys, "status", "--driver", "sim:inf", "--rig", str(rig), "--json")
    assert code == 0, err
    assert json.loads(out)["dx_pot_mm"] == pytest.approx(275.0, abs=0.01)  # at park, read true
    from runner_support import write_matrix

    matrix, log = write_matrix(tmp_path), tmp_path / "run.mcap"
    code, _, err = run_cli(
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
    assert code == 0, err
    raw = read_log(log)
    points = raw.decode("/cts/point")
    assert points and all(p["in_tolerance"] is True for p in points)
    assert max(abs(p["error"]["dx_mm"]) for p in points) < 0.01
    sample = raw.decode("/cts/samples")[-1]
    pot = load_rig(str(rig)).axes.dx.pot
    assert sample["dx_mm"] == pytest.approx(pot.counts_to_mm(sample["dx_counts"]), abs=1e-9)
    assert run_cli(capsys, "park", "--driver", "sim:inf", "--rig", str(rig), "--home")[0] == 0


# --- the INL correction against a truth with INL alone --------------------------------


def _corrected_error_counts(monkeypatch, tmp_path, truth: SimTruth, axis: str) -> float:
    """The calibrated potentiometer's largest error over its swept range, counts: its reading
    against where the carriage really is, in the step counts' frame of the sweep."""
    offsets = {}
    reference = pots_module._reference

    def remember(driver, log):
        reference(driver, log)
        offsets["nut"] = driver.link.device.model.nut_offset_mm()

    monkeypatch.setattr(pots_module, "_reference", remember)
    result = calibrate_pots(
        PotsRequest(
            driver="sim:inf",
            axes=(axis,),
            truth=truth,
            samples=20,
            settle_s=0.1,
            out=tmp_path / "cal.yaml",
            log=tmp_path / "pots.mcap",
        )
    )
    i = ("dx", "dyf", "dym").index(axis)
    sweep = result.sweeps[0]
    config = list(RIG.axes)[i]
    transfer = PotTransfer(truth.pots[i], config.pot, (config.stroke_mm.min, config.stroke_mm.max))
    calibrated = list(load_rig(str(result.written)).axes)[i].pot
    straight = PotCalibration(calibrated.counts_at_zero, calibrated.counts_per_mm, 16)
    positions = np.linspace(min(sweep.position_mm), max(sweep.position_mm), 1500)
    gain = calibrated.counts_per_mm
    errors = [
        (calibrated.counts_to_mm(transfer(x + offsets["nut"][i])) - x) * gain for x in positions
    ]
    left = [(straight.counts_to_mm(transfer(x + offsets["nut"][i])) - x) * gain for x in positions]
    assert np.max(np.abs(left)) > 20  # the INL that was there: 30 counts peak
    return float(np.max(np.abs(errors)))


def test_the_ripple_of_a_wire_wound_track_is_corrected_within_two_counts(tmp_path, monkeypatch):
    pot = PotTruth(inl_fraction=0.0005, inl_periods=5.5, noise_counts=2.0)
    truth = SimTruth(pots=(pot, pot, pot))
    assert _corrected_error_counts(monkeypatch, tmp_path, truth, "dx") < 2.0  # 0.95 measured


def test_a_bow_is_corrected_within_two_counts(tmp_path, monkeypatch):
    pot = PotTruth(inl_fraction=0.0005, inl_periods=0.0, noise_counts=2.0)
    truth = SimTruth(pots=(pot, pot, pot))
    assert _corrected_error_counts(monkeypatch, tmp_path, truth, "dym") < 2.0  # 1.85 measured


# --- the stated uncertainty and the decision rule ---------------------------------------


def test_a_reading_outside_the_table_says_so_in_its_uncertainty(tmp_path):
    path = tmp_path / "rig.yaml"
    path.write_text(
        _with_table(
            "{counts: [20000, 30000, 40000], inl_counts: [1, -1, 1], residual_counts: 0.5, "
            "uncorrected_counts: 30}"
        )
    )
    rig = load_rig(str(path))
    pot = rig.axes.dx.pot
    inside, outside = (100.0, 0.0, 0.0), (250.0, 0.0, 0.0)  # 28000 and 55000 counts
    u = [
        pose_uncertainty(
            rig, q, 0.0, tuple(a.pot.mm_to_counts(v) for a, v in zip(rig.axes, q, strict=False))
        )
        for q in (inside, outside)
    ]
    assert pot.covers(pot.mm_to_counts(100.0)) and not pot.covers(pot.mm_to_counts(250.0))
    assert "dx" not in u[0].uncorrected and "dx" in u[1].uncorrected
    assert u[1].x_mm > 10 * u[0].x_mm  # 30 counts uncorrected against 0.5 left
    assert u[0].assumed == ("potentiometers", "geometry")  # no calibration record


@pytest.mark.parametrize(
    ("error_mm", "verdict"),
    [
        (0.01, Verdict.IN),
        (0.035, Verdict.UNDECIDED),
        (0.065, Verdict.UNDECIDED),
        (0.08, Verdict.OUT),
    ],
)
def test_the_decision_rule_says_undecided_where_the_uncertainty_cannot_tell(error_mm, verdict):
    u = pose_uncertainty(RIG, (100.0, 0.0, 0.0), 0.0, (28000.0, 32768.0, 32768.0), None, 1)
    u = type(u)(x_mm=0.006, y_mm=0.008, alpha_deg=0.0001, movers_mm=(0, 0, 0))  # 2u = 0.02 mm
    assert decide(error_mm, 0.0, u, 0.05, 0.01) is verdict


# --- the geometry in the instrument's own frame -----------------------------------------


def _workspace_rms(fit, truth, frame) -> tuple[float, float]:
    d = workspace_difference(fit, truth, frame)
    return float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))), float(
        np.sqrt(np.mean(d[:, 2] ** 2))
    )


def test_the_fit_takes_a_tracker_in_its_own_frame_and_one_zeroed_at_rest_alike():
    """40 random poses at 0.02 mm / 0.005 deg: the fitted pose within 0.01 mm RMS of the
    truth over the workspace, in a tracker's frame and zeroed at rest, one fitted rig."""
    tracker, truth, frame = random_fit(7, zeroed_at_rest=False)
    rest, _, rest_frame = random_fit(7, zeroed_at_rest=True)
    for fit, f in ((tracker, frame), (rest, rest_frame)):
        assert fit_problems(fit) == []
        position, alpha = _workspace_rms(fit, truth, f)
        assert position < 0.01 and alpha < 0.003  # 0.0079 mm, 0.00107 deg for this seed
    np.testing.assert_allclose(tracker.rig_params, rest.rig_params, atol=1e-6)  # one rig
    # The frame's rotation is the tracker's; its offset also holds the movers' absolute zero
    # (the truth's zeros are off by up to 2 mm), which no frame offset can be told from.
    assert tracker.params[12] == pytest.approx(TRACKER[2], abs=0.01)
    assert np.hypot(*(tracker.params[10:12] - TRACKER[:2])) < 3.5
    names = [tracker.names[k] for k in tracker.identifiability.held]
    assert "dx_zero_mm" in names and "frame_x_mm" not in names  # the zeros held, not the frame
    combos = " ".join(tracker.identifiability.describe(tracker.names))
    assert "frame_x_mm" in combos and "dx_zero_mm" in combos


def test_a_tracker_frame_fitted_as_the_model_frame_fails_as_before(tmp_path, capsys):
    """--frame model keeps the old behaviour, the instrument read as in the model frame."""
    from campaign.calibration.measurements import Measurements, write_measurements

    _fit, truth, _ = random_fit(7, zeroed_at_rest=False)
    rng = np.random.default_rng(7)
    q, th = clear_candidates(RIG, 9, 3, 5.0)
    pick = rng.choice(len(q), 40, replace=False)
    csv = tmp_path / "tracker.csv"
    write_measurements(
        csv,
        Measurements(
            q[pick], th[pick], to_frame(TRACKER, pose_model(truth, q[pick], th[pick])) + 1e-3
        ),
    )
    rig = tmp_path / "rig.yaml"
    rig.write_text(TTP)
    args = ["calibrate", "geometry", str(csv), "--rig", str(rig), "--out", str(tmp_path / "o.yaml")]
    code, _, err = run_cli(capsys, *args, "--frame", "model")
    # The frame's 500 mm cannot be the movers' zeros and a rotation cannot be anything:
    # refused (it was exit 1, "would not load"), never written.
    assert code == 3 and "refused, nothing written" in err
    assert not (tmp_path / "o.yaml").exists()
    code, out, err = run_cli(capsys, *args, "--json")  # the default: the instrument's frame
    assert code == 0, err
    doc = json.loads(out)
    assert doc["frame"] == "instrument"
    assert doc["params"]["frame_x_mm"] == pytest.approx(500.0, abs=3.5)  # and the zeros
    assert doc["params"]["frame_rotation_deg"] == pytest.approx(1.5, abs=0.01)
    record = load_rig(str(tmp_path / "o.yaml")).calibration
    assert record is not None and record.geometry is not None and not record.origin_measured
    text = (tmp_path / "o.yaml").read_text()
    assert "transform:" in text and '    frame: "instrument"' in text


# --- the simulator's truth in the log, and in the analysis --------------------------------

TRUTH_YAML = """\
rig: ttp
pots:
  all: {gain_error: 0.002, offset_counts: 50, noise_counts: 1}
"""


def test_the_truth_is_logged_under_sim_truth_only_and_analyzed(tmp_path, capsys):
    from runner_support import write_matrix

    from campaign.analysis import load, summarize

    truth = tmp_path / "truth.yaml"
    truth.write_text(TRUTH_YAML)
    matrix = write_matrix(tmp_path)
    logs = {}
    for name, extra in (("plain", []), ("truth", ["--sim-truth", str(truth)])):
        logs[name] = tmp_path / f"{name}.mcap"
        code, _, err = run_cli(
            capsys,
            "run",
            str(matrix),
            "--driver",
            "sim:inf",
            "--yes",
            "--log",
            str(logs[name]),
            *extra,
        )
        assert code == 0, err
    assert "/sim/true_pose" not in read_log(logs["plain"]).topics.values()
    raw = read_log(logs["truth"])
    true = raw.decode("/sim/true_pose")
    points = raw.decode("/cts/point")
    at_points = [t for t in true if t["kind"] == "point"]
    assert len(at_points) == len(points)  # every measured attempt
    assert len([t for t in true if t["kind"] == "sample"]) > 10 * len(points)
    data = load([logs["truth"]])
    summary = summarize(data)
    final = data.points[data.points["decision"] == "accepted"]
    for (_, row), t in zip(data.points.iterrows(), at_points, strict=True):
        assert row["true_x_mm"] == t["x_mm"]
        assert row["truth_error_x_mm"] == pytest.approx(t["x_mm"] - row["commanded_x_mm"])
        assert row["measurement_error_x_mm"] == pytest.approx(row["measured_x_mm"] - t["x_mm"])
    assert summary.truth is not None and summary.truth.n == len(final)
    # The pots 0.2 % off and 50 counts: referenced at park on them, the model is 0.84 mm from
    # where it was sent, and the log's measured pose a third of a millimetre from the model.
    assert summary.truth.truth_position_rms_mm > 0.5
    assert summary.truth.measurement_position_rms_mm > 0.3
    assert summary.truth.verdicts_compared == summary.truth.verdicts_agreeing == len(final)
    assert (
        summary.uncertainty is not None
        and summary.uncertainty.assumed == "potentiometers, geometry"
    )
    code, out, _ = run_cli(capsys, "analyze", str(logs["truth"]))
    assert "against the simulator's truth" in out and "Stated standard uncertainty" in out


def test_no_truth_probe_on_a_real_driver():
    from drivers.sim.probe import true_pose_probe

    class Serial:
        link = object()

    assert true_pose_probe(Serial()) is None


def test_an_assumed_calibration_is_said_in_the_banner_and_the_log(tmp_path, capsys):
    from runner_support import write_matrix

    log = tmp_path / "run.mcap"
    code, out, err = run_cli(
        capsys,
        "run",
        str(write_matrix(tmp_path)),
        "--driver",
        "sim:inf",
        "--yes",
        "--log",
        str(log),
    )
    assert code == 0, err
    assert "CALIBRATION ASSUMED for the potentiometers and the geometry of rig 'ttp'" in out
    raw = read_log(log)
    assert raw.metadata["cts"]["calibration_assumed"] == "potentiometers, geometry"
    events = [e for e in raw.decode("/cts/event") if e["kind"] == "calibration"]
    assert len(events) == 1 and events[0]["level"] == "warning"
    point = raw.decode("/cts/point")[0]
    assert point["uncertainty"]["assumed"] == ["potentiometers", "geometry"]
    assert point["uncertainty"]["position_mm"] > 0


def test_yes_accepts_an_undecided_point_at_once():
    """A repeat would be no surer: the uncertainty that leaves it undecided stays. An out
    of tolerance one is repeated once, as before."""
    from campaign.runner.operator import AutoOperator, Decision

    class Result:
        attempt, in_tolerance = 1, False

        def __init__(self, verdict: Verdict) -> None:
            self.verdict = verdict

    undecided = AutoOperator().review(Result(Verdict.UNDECIDED))  # type: ignore[arg-type]
    assert undecided.decision is Decision.ACCEPTED
    assert undecided.reason == "undecided: accepted by --yes"
    assert AutoOperator().review(Result(Verdict.OUT)).decision is Decision.REPEATED  # type: ignore[arg-type]


def test_the_closing_line_counts_undecided_points_apart_from_out_of_tolerance(tmp_path, capsys):
    """An accepted point whose uncertainty could not tell in from out is not an out of
    tolerance one: the closing line counts each as the log records it."""
    from runner_support import MATRIX, write_matrix

    tight = "defaults:\n  tolerance: {position_mm: 0.003, alpha_deg: 0.01}\n"
    matrix = write_matrix(tmp_path, MATRIX.replace("runs:\n", tight + "runs:\n", 1))
    log = tmp_path / "run.mcap"
    code, out, err = run_cli(
        capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)
    )
    assert code == 0, err
    accepted = [p for p in read_log(log).decode("/cts/point") if p["decision"] == "accepted"]
    out_count = sum(p["in_tolerance"] is False for p in accepted)
    undecided = sum(p["in_tolerance"] == "undecided" for p in accepted)
    assert undecided > 0 and out_count > 0  # the tolerance is at the noise: both kinds occur
    assert f"{len(accepted)} accepted ({out_count} out of tolerance, {undecided} undecided)" in out


# --- the origin: held as the rig file's, or tied by a reference mark ---------------------


def test_without_a_reference_the_origin_stays_the_rig_files_and_the_uncertainty_is_the_shapes():
    """The tilt zero (the Y zeros' difference) is fitted, the movers' common zero held: the
    pose at the movers' zero stays where the rig file has it, and the stated uncertainty
    over the workspace is the shape's (it was 0.13 mm: dyf's zero held, dym's fitted)."""
    from campaign.calibration.geometry import _propagated_sigma, workspace_grid

    fit, _truth, _ = random_fit(7, zeroed_at_rest=False)
    held = {fit.names[k] for k in fit.identifiability.held}
    assert {"dx_zero_mm", "y_zero_mm"} <= held and "tilt_zero_mm" not in held
    assert not fit.origin_measured
    zero = np.zeros((1, 3)), np.zeros(1)
    moved = pose_model(fit.rig_params, *zero) - pose_model(fit.prior[:10], *zero)
    assert np.hypot(*moved[0, :2]) < 0.01  # first order: 0.005 mm for a 0.18 mm tilt
    assert fit.rig_params[8] - fit.rig_params[7] == pytest.approx(fit.params[8])  # dym - dyf
    q, th = workspace_grid(RIG)
    assert _propagated_sigma(fit, q, th)[0] < 0.012  # 0.0077 mm


def test_a_reference_mark_ties_the_tracker_frame_and_the_zeros_are_measured(capsys):
    """The tracker reads the model frame's origin (the mean of 25 readings): the fit then
    measures the movers' zeros, and the fitted rig is the truth in the model frame itself."""
    from campaign.daq import InstrumentFrame, read_mark

    tracker, truth, frame = random_fit(7, zeroed_at_rest=False)
    code, out, err = run_cli(
        capsys,
        "instrument-sim",
        "--x-mm",
        "500",
        "--y-mm",
        "-200",
        "--rotation-deg",
        "1.5",
        "--read-reference",
        "0,0",
        "--samples",
        "25",
    )
    assert code == 0 and "--reference-sigma-mm 0.004" in err
    reading = tuple(float(v) for v in out.strip().split(","))
    assert reading == pytest.approx(
        read_mark(InstrumentFrame(500, -200, 1.5), (0, 0), 25), abs=1e-4
    )
    assert np.hypot(reading[0] - 500, reading[1] + 200) < 0.02
    rng = np.random.default_rng(7)
    q, th = clear_candidates(RIG, 9, 3, 5.0)
    pick = rng.choice(len(q), 40, replace=False)
    q, th = q[pick], th[pick]
    noise = rng.normal(0.0, 1.0, (40, 3)) * np.array([0.02, 0.02, 0.005])
    measured = to_frame(frame, pose_model(truth, q, th) + noise)
    refs = np.array([[*reading, 0.0, 0.0]])
    fit = fit_geometry(
        params_of(RIG.geometry),
        q,
        th,
        measured,
        frame=True,
        references=refs,
        reference_sigma_mm=0.004,
    )
    assert fit_problems(fit) == [] and fit.origin_measured
    assert not {"dx_zero_mm", "dyf_zero_mm", "dym_zero_mm"} & {
        fit.names[k] for k in fit.identifiability.held
    }
    grid_q, grid_th = clear_candidates(RIG, 9, 5, 0.0)
    d = pose_model(fit.rig_params, grid_q, grid_th) - pose_model(truth, grid_q, grid_th)
    assert np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)) < 0.02  # in the model frame itself
    assert not tracker.origin_measured  # without the mark the origin is the rig file's

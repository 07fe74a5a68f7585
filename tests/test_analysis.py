"""`cts analyze` and campaign.analysis: the numbers checked against independent computations.

The expected values come from the decoded messages with plain Python (statistics, math),
from the simulator's known ADC gain error, or from synthetic logs with chosen errors.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from analysis_support import GAIN, Decision, gain_log, write_synthetic
from hypothesis import given, settings
from hypothesis import strategies as st

from campaign.analysis import AnalysisError, load, summarize
from campaign.analysis.stats import error_stats, final_mask
from campaign.analysis.tables import timing_table
from campaign.cli import main
from campaign.log.reader import read_log
from schemas.rig import load_rig

FIELDS = ("x_mm", "y_mm", "alpha_deg", "dx_mm", "dyf_mm", "dym_mm")
TOL = {"A": (0.08, 0.05), "B": (0.2, 0.1)}  # the matrix's tolerances (analysis_support.MATRIX)


@pytest.fixture(scope="module")
def gain(tmp_path_factory) -> Path:
    # The operator repeats A#2 once; every other point is accepted at once.
    return gain_log(tmp_path_factory.mktemp("gain"), reviews=["a", "r", "a"])


@pytest.fixture(scope="module")
def gain_data(gain):
    return load([gain])


def finals_by_hand(path: Path) -> dict[tuple[str, int], dict]:
    """The last accepted, measured decision of each (run, index), in plain Python."""
    finals = {}
    for d in read_log(path).decode("/cts/point"):
        if d["decision"] == "accepted" and d["measured"] is not None:
            finals[(d["run"], d["index"])] = d
    return finals


def test_error_statistics_equal_a_plain_computation(gain, gain_data):
    finals = finals_by_hand(gain)
    summary = summarize(gain_data)
    assert len(finals) == 9
    for q in ("dx_mm", "dyf_mm", "dym_mm", "x_mm", "y_mm", "alpha_deg", "position_mm"):
        if q == "position_mm":
            e = [math.hypot(d["error"]["x_mm"], d["error"]["y_mm"]) for d in finals.values()]
        else:
            e = [d["measured"][q] - d["commanded"][q] for d in finals.values()]
        stats = summary.error(q)
        assert stats.n == 9
        assert stats.max_abs == pytest.approx(max(abs(v) for v in e), rel=1e-12)
        assert stats.mean == pytest.approx(sum(e) / len(e), rel=1e-9, abs=1e-15)
        assert stats.rms == pytest.approx(math.sqrt(sum(v * v for v in e) / len(e)), rel=1e-12)


def test_mover_errors_follow_the_injected_adc_gain(gain, gain_data):
    """Referenced at park on pots reading GAIN times long, a mover commanded to T is measured
    at T + (GAIN - 1) (T - m(park)), m(park) being the pot's reading at park."""
    rig = load_rig("ttp")
    final = gain_data.points[final_mask(gain_data.points)]
    residuals = []
    for k, axis in enumerate(("dx", "dyf", "dym")):
        cal = list(rig.axes)[k].pot
        reading = (GAIN - 1) * cal.counts_at_zero / cal.counts_per_mm + GAIN * rig.park_mm[k]
        target = final[f"commanded_{axis}_mm"].to_numpy()
        expected = (GAIN - 1) * (target - reading)
        residuals.extend(final[f"error_{axis}_mm"].to_numpy() - expected)
    # What is left is noise: the ADC's 2 counts rms (0.011 mm on X) through the median of
    # the settle tail (about 6 samples), whole steps, the simulator's few-micrometre
    # scatter and INL, about 0.007 mm rms together. Judged as a whole, not point by point:
    # 27 values against a 2-sigma bound each would fail for some seeds.
    rms = float(np.sqrt(np.mean(np.square(residuals))))
    assert len(residuals) == 27
    assert rms < 0.012  # 0.0035-0.006 for seeds 7-10; the gain model left out: 0.042
    assert max(abs(r) for r in residuals) < 0.035  # five sigma
    assert summarize(gain_data).error("dx_mm").mean < -0.05  # a real bias, well above the noise


def test_counts_tolerance_and_repeatability(gain, gain_data):
    summary = summarize(gain_data)
    c = summary.counts
    assert (c.accepted, c.skipped, c.repeated, c.aborted, c.not_done) == (9, 0, 1, 0, 0)
    finals = finals_by_hand(gain)
    outside = sorted(
        key
        for key, d in finals.items()
        if math.hypot(d["error"]["x_mm"], d["error"]["y_mm"]) > TOL[key[0]][0]
        or abs(d["error"]["alpha_deg"]) > TOL[key[0]][1]
    )
    assert sorted((o.run, o.index) for o in summary.out_of_tolerance) == outside
    # The runner's verdict is the decision rule's (cts_core.uncertainty.decide): out, or
    # undecided where twice the stated uncertainty reaches back inside the tolerance.
    assert {o.logged_in_tolerance for o in summary.out_of_tolerance} <= {False, "undecided"}
    assert {d["in_tolerance"] for k, d in finals.items() if k not in outside} <= {
        True,
        "undecided",
    }
    for key, d in finals.items():
        u, e = d["uncertainty"], d["error"]
        position, alpha = math.hypot(e["x_mm"], e["y_mm"]), abs(e["alpha_deg"])
        if (
            position - 2 * u["position_mm"] > TOL[key[0]][0]
            or alpha - 2 * u["alpha_deg"] > TOL[key[0]][1]
        ):
            assert d["in_tolerance"] is False
        elif (
            position + 2 * u["position_mm"] <= TOL[key[0]][0]
            and alpha + 2 * u["alpha_deg"] <= TOL[key[0]][1]
        ):
            assert d["in_tolerance"] is True
        else:
            assert d["in_tolerance"] == "undecided"
    # B runs 3 passes of 2 points: index 1, 3, 5 are point 1. A#2 was measured twice.
    spreads = {(s.kind, s.run, s.point): s for s in summary.repeatability}
    assert set(spreads) == {("passes", "B", 1), ("passes", "B", 2), ("attempts", "A", 2)}
    xs = [finals[("B", i)]["measured"]["x_mm"] for i in (1, 3, 5)]
    assert spreads["passes", "B", 1].std_x_mm == pytest.approx(statistics.stdev(xs), rel=1e-9)
    assert spreads["passes", "B", 1].range_x_mm == pytest.approx(max(xs) - min(xs), rel=1e-9)
    tries = [d for d in read_log(gain).decode("/cts/point") if (d["run"], d["index"]) == ("A", 2)]
    assert [d["decision"] for d in tries] == ["repeated", "accepted"]
    ys = [d["measured"]["y_mm"] for d in tries]
    assert spreads["attempts", "A", 2].std_y_mm == pytest.approx(statistics.stdev(ys), rel=1e-9)


def test_times_against_the_plan(gain, gain_data):
    summary = summarize(gain_data)
    t = summary.timing
    decisions = read_log(gain).decode("/cts/point")
    assert t.actual_move_s == pytest.approx(sum(d["move_s"] for d in decisions))
    assert t.actual_settle_s == pytest.approx(sum(d["settle_s"] for d in decisions))
    assert t.planned_settle_s == pytest.approx(3 * 0.2 + 6 * 0.3)
    plan = gain_data.plan
    assert t.planned_move_s == pytest.approx(sum(p.move_s for p in plan.points))
    assert t.mean_move_excess_s is not None and t.max_move_excess_s >= t.mean_move_excess_s
    # The table: one column per quantity (no header twice), difference signed, never "-0.0".
    table = timing_table(summary)
    assert table.columns == ("", "actual", "planned", "actual - planned")
    move = table.rows[0]
    assert move[0] == "move, all attempts"
    expected = round(t.actual_move_s - t.planned_move_s, 1) + 0.0
    assert move[3] == f"{expected:+.1f} s" and move[3] != "-0.0 s"


def test_frames_equal_the_messages(gain, gain_data):
    raw = read_log(gain)
    samples = raw.decode("/cts/samples")
    frame = gain_data.samples
    assert len(frame) == len(samples)
    for col in ("run", "index", "attempt", "phase", "dx_counts", "dym_mm"):
        assert frame[col].tolist() == [s[col] for s in samples]
    assert frame["log_time_ns"].tolist() == [t for t, _ in raw.messages["/cts/samples"]]
    points = gain_data.points
    decisions = raw.decode("/cts/point")
    for f in FIELDS:
        assert points[f"commanded_{f}"].tolist() == [d["commanded"][f] for d in decisions]
        assert points[f"error_{f}"].to_numpy() == pytest.approx(
            points[f"measured_{f}"] - points[f"commanded_{f}"], abs=1e-12
        )
    assert points["tolerance_position_mm"].tolist() == [TOL[d["run"]][0] for d in decisions]
    assert gain_data.events["kind"].iloc[0] == "started"


def test_synthetic_known_errors(tmp_path):
    """Chosen errors, repeated / skipped / aborted decisions: the counted values exactly."""
    log = write_synthetic(
        tmp_path / "s.mcap",
        [
            Decision("R", 1, "repeated", attempt=1, error=(9, 9, 9, 9, 9, 9)),  # not counted
            Decision("R", 1, "accepted", attempt=2, error=(0.03, -0.04, 0.01, 0.1, 0.2, -0.3)),
            Decision("R", 2, "skipped", error=None),
            Decision("R", 3, "accepted", error=(-0.01, 0.0, -0.03, -0.1, 0.0, 0.3)),
            Decision("R", 4, "aborted", error=None),
        ],
    )
    s = summarize(load([log]))
    c = s.counts
    assert (c.accepted, c.skipped, c.repeated, c.aborted) == (2, 1, 1, 1)
    x = s.error("x_mm")
    assert (x.n, x.max_abs, x.mean, x.rms) == pytest.approx((2, 0.03, 0.01, math.sqrt(0.0005)))
    assert s.error("position_mm").max_abs == pytest.approx(0.05)
    assert s.error("position_mm").mean == pytest.approx(0.03)
    assert s.error("dym_mm").mean == pytest.approx(0.0, abs=1e-12)
    assert s.error("dym_mm").rms == pytest.approx(0.3)
    # The plan cannot be rebuilt (no attachments): the runner's verdict is used.
    assert "logged in_tolerance" in s.tolerance_source
    assert [(o.run, o.index) for o in s.out_of_tolerance] == []
    # Times of the accepted points, each of their attempts: R1 twice and R3 (2 s each).
    assert s.timing.actual_move_s == pytest.approx(6.0) and s.timing.planned_move_s is None


def test_crashed_log_is_read_up_to_its_last_decision(tmp_path, capsys):
    log = write_synthetic(
        tmp_path / "c.mcap",
        [Decision("R", i, error=(0.01 * i, 0, 0, 0, 0, 0)) for i in range(1, 4)],
        samples_per_point=50,
        finish=False,
    )
    data = load([log])
    assert not data.logs[0].complete and "unfinished" in data.logs[0].recovery_note
    assert summarize(data).error("x_mm").max_abs == pytest.approx(0.03)
    with pytest.raises(SystemExit) as exit_:
        main(["analyze", str(log)])
    assert exit_.value.code is None or exit_.value.code == 0
    assert "unfinished log" in capsys.readouterr().out


def test_truncated_real_log(gain, tmp_path):
    data = gain.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    loaded = load([cut])
    assert not loaded.logs[0].complete
    kept = read_log(cut).decode("/cts/point")
    assert len(loaded.points) == len(kept) and 0 < len(kept) < 10


def test_resumed_campaign_chain(tmp_path, capsys):
    first = write_synthetic(tmp_path / "one.mcap", [Decision("R", 1, error=(0.02, 0, 0, 0, 0, 0))])
    second = write_synthetic(
        tmp_path / "two.mcap",
        [Decision("R", 2, error=(-0.04, 0, 0, 0, 0, 0))],
        resumes="one.mcap",
        t0_ns=2_000_000_000_000,
    )
    alone = load([second])
    assert alone.missing == [str(tmp_path / "one.mcap")]
    both = load([second, first])  # given in any order, put in campaign order
    assert [log.path.name for log in both.logs] == ["one.mcap", "two.mcap"]
    assert both.missing == [] and both.points["session"].tolist() == [0, 1]
    assert summarize(both).error("x_mm").mean == pytest.approx(-0.01)
    main_exit(["analyze", str(second)])
    assert "named by 'resumes' but not given" in capsys.readouterr().out


def main_exit(argv: list[str]) -> int:
    try:
        main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def test_logs_of_different_campaigns_are_refused(tmp_path, capsys):
    a = write_synthetic(tmp_path / "a.mcap", [Decision("R", 1)], campaign="one")
    b = write_synthetic(tmp_path / "b.mcap", [Decision("R", 1)], campaign="two")
    with pytest.raises(AnalysisError):
        load([a, b])
    assert main_exit(["analyze", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert "different campaigns" in err and "Traceback" not in err
    assert main_exit(["analyze", str(tmp_path / "none.mcap")]) == 2


def test_out_folder_files(gain, tmp_path, capsys):
    out = tmp_path / "out"
    assert main_exit(["analyze", str(gain), "--out", str(out), "--format", "json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["counts"]["accepted"] == 9
    assert json.loads((out / "summary.json").read_text()) == summary
    points = pd.read_csv(out / "points.csv")
    assert len(points) == 10 and int(points["final"].sum()) == 9
    assert list(points.columns[12:15]) == ["commanded_x_mm", "measured_x_mm", "error_x_mm"]
    parquet = pd.read_parquet(out / "points.parquet")
    assert list(parquet.columns) == list(points.columns)
    assert parquet["error_x_mm"].to_numpy() == pytest.approx(points["error_x_mm"].to_numpy())
    assert parquet["run"].tolist() == points["run"].tolist()
    samples = pd.read_parquet(out / "samples.parquet")
    assert len(samples) == len(read_log(gain).decode("/cts/samples"))
    for png in ("errors.png", "xy.png", "traces.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 3
    assert "http://" not in page and "https://" not in page and "<link" not in page
    assert "analysis-test" in page and "Repeatability" in page


def test_csv_format_is_the_points_table(gain, capsys):
    assert main_exit(["analyze", str(gain), "--format", "csv"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("session,log_time_ns,t_s,run,index") and len(lines) == 11


# --- laws ---------------------------------------------------------------------------------

errors_lists = st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=50)


@given(errors_lists)
def test_statistics_laws(values):
    s = error_stats("x_mm", np.array(values), ["R"] * len(values), list(range(len(values))))
    assert s.max_abs >= s.rms - 1e-12 >= abs(s.mean) - 2e-12
    assert s.rms == pytest.approx(float(np.sqrt(np.mean(np.square(values)))), abs=1e-12)
    assert abs(values[s.worst_index]) == s.max_abs
    flipped = error_stats("x_mm", -np.array(values), ["R"] * len(values), list(range(len(values))))
    assert (flipped.max_abs, flipped.rms, flipped.mean) == pytest.approx(
        (s.max_abs, s.rms, -s.mean)
    )


decision_lists = st.lists(
    st.tuples(
        st.integers(1, 4),
        st.sampled_from(["accepted", "repeated", "skipped", "aborted"]),
        st.booleans(),
    ),
    max_size=30,
)


@settings(max_examples=200)
@given(decision_lists)
def test_final_mask_is_the_last_measured_acceptance_of_each_point(rows):
    points = pd.DataFrame(
        {
            "run": ["R"] * len(rows),
            "index": [r[0] for r in rows],
            "decision": [r[1] for r in rows],
            "measured_x_mm": [1.0 if r[2] else np.nan for r in rows],
        }
    )
    mask = final_mask(points).tolist() if rows else []
    expected = [False] * len(rows)
    last = {}
    for k, (index, decision, measured) in enumerate(rows):
        if decision == "accepted" and measured:
            last[index] = k
    for k in last.values():
        expected[k] = True
    assert mask == expected


def test_plan_is_rebuilt_when_the_csvs_sit_in_a_sub_folder(tmp_path):
    from campaign.analysis.context import rebuild
    from campaign.cli import main
    from campaign.log.reader import read_log

    (tmp_path / "traj").mkdir()
    (tmp_path / "traj" / "drop.csv").write_text("x_mm,y_mm,alpha_deg\n30,-20,0\n40,-30,-1\n")
    matrix = tmp_path / "m.yaml"
    matrix.write_text(
        "campaign: sub\nruns:\n  - {id: A, mach: 0.8, pressure_bar: 1.0, theta_deg: 0, settle_s: 0,\n"
        "     points: [{csv: traj/drop.csv}]}\n"
    )
    log = tmp_path / "sub.mcap"
    with pytest.raises(SystemExit) as info:
        main(["run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log)])
    assert info.value.code in (0, None)
    raw = read_log(log)
    assert "csv/traj/drop.csv" in raw.attachments
    context = rebuild(raw)
    assert context.note == "" and context.plan is not None
    assert [(p.point.x_mm, p.point.y_mm) for p in context.plan.points] == [(30, -20), (40, -30)]

"""cts calibrate against the simulator's truth (docs/calibration.md): the issue's targets."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from campaign.calibration import pots as pots_module
from campaign.calibration.geometry import (
    GeometryRequest,
    PlanRequest,
    calibrate_geometry,
    plan_geometry,
    workspace_grid,
)
from campaign.calibration.measurements import Measurements, write_measurements
from campaign.calibration.pots import PotsRequest, calibrate_pots
from campaign.calibration.rigtext import Change, _split_comment, apply_changes
from cts_core.calibration import (
    PARAM_NAMES,
    fit_geometry,
    fit_pot,
    params_of,
    pose_jacobian,
    pose_model,
    workspace_error,
)
from drivers.sim.truth import PotTruth, SimTruth, targets_example
from schemas.rig import load_rig

RIG = load_rig("ttp")


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(-5e4, 5e4),
    b=st.floats(50, 500) | st.floats(-500, -50),
    backlash=st.floats(0, 0.2),
    n=st.integers(2, 12),
)
def test_a_noiseless_sweep_is_fitted_exactly(a, b, backlash, n):
    x = np.linspace(-40.0, 90.0, n)
    pos = np.concatenate((x, x[::-1]))
    d = np.concatenate((np.ones(n), -np.ones(n)))
    counts = a + b * (pos - d * backlash / 2)
    fit = fit_pot(pos, d, counts)
    assert fit.counts_at_zero == pytest.approx(a, abs=1e-6 * max(1.0, abs(a)))
    assert fit.counts_per_mm == pytest.approx(b, rel=1e-9)
    assert fit.backlash_mm == pytest.approx(backlash, abs=1e-9)
    assert fit.inl_max_mm < 1e-6


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=10, max_size=10))
def test_noiseless_poses_give_the_true_geometry_back(errors):
    p0 = params_of(RIG.geometry)
    true = p0 + np.array(errors) * np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 0.1])
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    fit = fit_geometry(p0, q, th, pose_model(true, q, th))
    free = list(fit.identifiability.free)
    assert [PARAM_NAMES[k] for k in fit.identifiability.held] == [
        "p02_offset_x_mm",
        "p02_offset_y_mm",
    ]  # the model frame moves with P0.2: never identifiable, never fitted
    np.testing.assert_allclose(fit.params[free], true[free], atol=1e-7)


def test_the_jacobian_is_the_derivative_of_the_pose():
    p = params_of(RIG.geometry) + 0.3
    q, th = workspace_grid(RIG, per_axis=3, thetas=2)
    numeric = np.empty((len(q), 3, len(p)))
    for k in range(len(p)):
        e = np.zeros(len(p))
        e[k] = 1e-6
        numeric[:, :, k] = (pose_model(p + e, q, th) - pose_model(p - e, q, th)) / 2e-6
    np.testing.assert_allclose(pose_jacobian(p, q, th), numeric, atol=1e-6)


def test_the_rig_text_keeps_its_comments_and_says_what_changed():
    text = Path("schemas/rigs/ttp.yaml").read_text()
    new, previous = apply_changes(
        text,
        [
            Change(("axes", "dyf", "pot", "counts_per_mm"), 303.1, "INL RMS 0.01 mm"),
            Change(("axes", "dyf", "backlash_mm"), 0.025, ""),
            Change(("geometry", "theta_offset_deg"), 0.2, "se 0.01 deg"),
        ],
        "CALIBRATED 2026-01-01",
    )
    assert previous == {
        "axes.dyf.pot.counts_per_mm": "300",
        "axes.dyf.backlash_mm": "0.02",
        "geometry.theta_offset_deg": "absent",
    }
    old_lines, new_lines = text.splitlines(), new.splitlines()
    changed = [line for line in new_lines if line not in old_lines]
    assert len(changed) == 3 and all("# CALIBRATED 2026-01-01: " in line for line in changed)
    assert "pot: {counts_at_zero: 32768, counts_per_mm: 303.1, adc_bits: 16}" in new
    # Every comment of the lines not changed is still there.
    assert (
        sum(line.count("#") for line in new_lines) == sum(line.count("#") for line in old_lines) + 1
    )
    dyf = load_rig_file_text(new).axes.dyf
    assert dyf.pot.counts_per_mm == 303.1 and dyf.backlash_mm == 0.025


def load_rig_file_text(text):
    from schemas.rig import RigFile
    from schemas.source import load_yaml
    from schemas.validation import validate_doc

    return validate_doc(RigFile, load_yaml(text, "x.yaml")).to_rig()


def _run_pots(tmp_path, truth, axes, monkeypatch, **kw):
    frames = {}
    reference = pots_module._reference

    def remember(driver, log):
        reference(driver, log)
        frames["nut_offset_mm"] = driver.link.device.model.nut_offset_mm()

    monkeypatch.setattr(pots_module, "_reference", remember)
    request = PotsRequest(
        driver="sim:inf",
        axes=axes,
        truth=truth,
        points=11,
        samples=10,
        settle_s=0.1,
        out=tmp_path / "cal.yaml",
        log=tmp_path / "pots.mcap",
        **kw,
    )
    return calibrate_pots(request), frames["nut_offset_mm"]


def test_pots_meet_the_targets_against_a_truth_they_are_not_told(tmp_path, monkeypatch):
    """Gain 1 % off, offset 50 counts, INL 0.05 % of span, noise 2 counts."""
    truth = targets_example()
    result, nut_offset = _run_pots(tmp_path, truth, ("dx", "dyf", "dym"), monkeypatch)
    assert result.written == tmp_path / "cal.yaml"
    calibrated = load_rig(str(result.written))
    for i, sweep in enumerate(result.sweeps):
        axis = list(RIG.axes)[i]
        line = truth.pots[i].calibration(axis.pot)
        fit = sweep.fit
        assert abs(fit.counts_per_mm / line.counts_per_mm - 1) < 0.0005
        assert abs(fit.backlash_mm - truth.backlash_mm[i]) < 0.005
        assert fit.noise_counts == pytest.approx(2.0, rel=0.15)
        # The steps were referenced on the old calibration: the fitted zero is the step
        # frame's, so the truth to compare with is the counts there (docs/calibration.md).
        expected = line.mm_to_counts(nut_offset[i])
        # The INL (30 counts peak) does not average out over the part of a Y stroke that
        # is clear of the envelope: 2 counts is met on dx's full stroke, 4 on the Y axes.
        assert abs(fit.counts_at_zero - expected) < (2.0 if i == 0 else 4.0)
        assert list(calibrated.axes)[i].pot.counts_per_mm == pytest.approx(fit.counts_per_mm)
    assert result.log.exists() and result.plot.exists()
    text = result.written.read_text()
    assert text.count("CALIBRATED") == 7  # the pot and backlash lines of three axes, the record


def test_pots_offset_within_two_counts_without_inl(tmp_path, monkeypatch):
    pot = PotTruth(gain_error=0.01, offset_counts=50.0, noise_counts=2.0)
    truth = SimTruth(pots=(pot, pot, pot), backlash_mm=(0.03, 0.025, 0.035))
    result, nut_offset = _run_pots(tmp_path, truth, ("dyf",), monkeypatch)
    fit = result.sweeps[0].fit
    line = pot.calibration(RIG.axes.dyf.pot)
    assert abs(fit.counts_at_zero - line.mm_to_counts(nut_offset[1])) < 2.0
    assert abs(fit.counts_per_mm / line.counts_per_mm - 1) < 0.0005


def test_a_gain_far_off_is_refused_without_force(tmp_path, monkeypatch):
    from campaign.errors import SafetyRefusal

    pot = PotTruth(gain_error=0.08, noise_counts=1.0)
    truth = SimTruth(pots=(pot, pot, pot))
    with pytest.raises(SafetyRefusal, match=r"gain .* off the rig file"):
        _run_pots(tmp_path, truth, ("dyf",), monkeypatch, end_margin_mm=12.0)
    assert not (tmp_path / "cal.yaml").exists()


@pytest.mark.long_running
def test_geometry_meets_the_targets_on_the_planned_poses(tmp_path):
    """Every parameter off by up to 2 mm, theta by 0.2 deg; 30 planned poses measured with
    0.02 mm / 0.005 deg of noise: the workspace error after is below 0.01 mm / 0.003 deg."""
    plan = plan_geometry(PlanRequest(count=30, out=tmp_path / "poses.yaml"))
    assert "p02_offset_x_mm" in plan.held
    assert load_matrix_ok(tmp_path / "poses.yaml")
    rng = np.random.default_rng(2026)
    p0 = params_of(RIG.geometry)
    truth = p0 + rng.uniform(-2, 2, len(p0))
    truth[9] = 0.2
    noise = rng.normal(0, 1, (30, 3)) * [0.02, 0.02, 0.005]
    measured = pose_model(truth, plan.movers_mm, plan.theta_deg) + noise
    csv = tmp_path / "measured.csv"
    write_measurements(csv, Measurements(plan.movers_mm, plan.theta_deg, measured))
    result = calibrate_geometry(GeometryRequest([csv], out=tmp_path / "geo.yaml", frame="model"))
    q, th = workspace_grid(RIG)
    before = workspace_error(p0, truth, q, th)
    assert before[0] > 1.0  # it was millimetres before
    error = pose_model(result.fit.params, q, th) - pose_model(truth, q, th)
    rms_x, rms_y, rms_alpha = np.sqrt(np.mean(error**2, axis=0))
    # Each coordinate's RMS (the distance in the plane is sqrt(2) times that).
    assert rms_x <= 0.01 and rms_y <= 0.01 and rms_alpha <= 0.003
    # The rig file written gives the same poses as the fit (zeros in the pots' counts).
    rig = load_rig(str(tmp_path / "geo.yaml"))
    zeros = []
    for i, axis in enumerate(rig.axes):
        zeros.append(
            (list(RIG.axes)[i].pot.counts_at_zero - axis.pot.counts_at_zero)
            / axis.pot.counts_per_mm
        )
    written = params_of(rig.geometry, tuple(zeros))
    assert workspace_error(written, result.fit.params, q, th)[0] < 1e-3


def load_matrix_ok(path):
    from schemas.expand import load_matrix

    return load_matrix(path) is not None


# --- the rig-file editor on other layouts than ttp.yaml's -----------------------------------

# Each layout holds the same values; the editor must change exactly the values asked for in
# every one of them, whatever the style, the order of the keys or where the comments are.
LAYOUTS = {
    "block, comments on their own lines": """\
# A rig written out in block style.
name: other   # the rig's name
axes:
  # The X mover first.
  dx:
    backlash_mm: 0.02
    pot:
      # calibrated in 2020, by hand
      counts_per_mm: 180   # old calibration
      counts_at_zero: 10000
      adc_bits: 16
  dyf:
    pot:
      counts_at_zero: 32768
      counts_per_mm: 300
    # measured with a dial gauge
    backlash_mm: 0.025
geometry:
  # from the drawings
  sting_tip_mm: 182.109
  support_length_mm: 300   # L
""",
    "flow mappings, keys in another order": """\
geometry: {support_length_mm: 300, sting_tip_mm: 182.109}   # L and S_T
name: other
axes:
  dyf:
    backlash_mm: 0.025  # dial gauge
    pot: { counts_per_mm: 300 , counts_at_zero: 32768 }
  # The X mover last.
  dx:
    pot: {adc_bits: 16, counts_at_zero: 10000, counts_per_mm: 180}  # old calibration
    backlash_mm: 0.02
""",
    "quotes, hashes in strings, blank lines": """\
name: "other # not a comment"

axes:

  dx:
    pot: {counts_at_zero: 10000, counts_per_mm: 180, adc_bits: 16}
    backlash_mm: 0.02   # 'quoted # in a comment'
  dyf:
    pot:
      counts_per_mm: 300
      counts_at_zero: 32768
    backlash_mm: 0.025
# between blocks
geometry:
  support_length_mm: 300
  sting_tip_mm: 182.109
""",
}
EDITABLE = (
    ("axes", "dx", "pot", "counts_at_zero"),
    ("axes", "dx", "pot", "counts_per_mm"),
    ("axes", "dx", "backlash_mm"),
    ("axes", "dyf", "pot", "counts_at_zero"),
    ("axes", "dyf", "pot", "counts_per_mm"),
    ("axes", "dyf", "backlash_mm"),
    ("geometry", "support_length_mm"),
    ("geometry", "sting_tip_mm"),
)


def _flat(doc, path=()):
    """A document's leaves by path; a string leaf as its length (approx compares numbers)."""
    if isinstance(doc, dict):
        return {k: v for key, value in doc.items() for k, v in _flat(value, (*path, key)).items()}
    return {".".join(path): len(doc) if isinstance(doc, str) else doc}


def _set(doc, path, value):
    for key in path[:-1]:
        doc = doc[key]
    doc[path[-1]] = value


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@settings(max_examples=30, deadline=None)
@given(
    picks=st.lists(st.sampled_from(EDITABLE), min_size=1, max_size=len(EDITABLE), unique=True),
    values=st.lists(
        st.floats(-1e6, 1e6, allow_nan=False).map(lambda v: round(v, 4)),
        min_size=len(EDITABLE),
        max_size=len(EDITABLE),
    ),
)
def test_the_rig_text_editor_changes_exactly_the_values_asked_for_in_any_layout(
    layout, picks, values
):
    import yaml

    text = LAYOUTS[layout]
    changes = [Change(path, v, "a note") for path, v in zip(picks, values, strict=False)]
    new, previous = apply_changes(text, changes, "CALIBRATED 2026-01-01")
    expected = yaml.safe_load(text)
    for change in changes:
        old = expected
        for key in change.path:
            old = old[key]
        assert float(previous[".".join(change.path)]) == old
        _set(expected, change.path, change.value)
    # The values asked for (written to 1e-9 relative, `rigtext.number`), and nothing else.
    assert _flat(yaml.safe_load(new)) == pytest.approx(_flat(expected), rel=1e-9)
    # Every line not changed is as it was, in its place: the comments on their own lines
    # and those of the values not changed are all still there. A changed line's comment is
    # the calibration's (docs/calibration.md), naming the value it replaced.
    old_lines, new_lines = text.splitlines(), new.splitlines()
    assert len(new_lines) == len(old_lines)
    changed = [k for k, (a, b) in enumerate(zip(old_lines, new_lines, strict=True)) if a != b]
    assert len(changed) <= len(changes)
    for k in changed:
        assert new_lines[k].count("# CALIBRATED 2026-01-01: ") == 1
        assert _split_comment(new_lines[k])[0].rstrip().startswith(old_lines[k].split(":")[0])
    stamped = "".join(new_lines[k] for k in changed)
    for change in changes:
        assert f"{change.path[-1]} was {previous['.'.join(change.path)]}, a note" in stamped


def test_a_value_the_file_does_not_have_is_added_at_the_end_of_its_block():
    import yaml

    text = LAYOUTS["block, comments on their own lines"]
    new, previous = apply_changes(
        text, [Change(("geometry", "theta_offset_deg"), 0.2, "se 0.001 deg")], "CALIBRATED x"
    )
    assert previous == {"geometry.theta_offset_deg": "absent"}
    assert yaml.safe_load(new)["geometry"]["theta_offset_deg"] == 0.2
    lines = new.splitlines()
    assert lines[-1].startswith(
        "  theta_offset_deg: 0.2  # CALIBRATED x: theta_offset_deg was absent"
    )
    assert lines[:-1] == text.splitlines()


def test_a_key_missing_from_a_flow_mapping_is_added_inside_it():
    import yaml

    text = "axes:\n  dx:\n    pot: {counts_at_zero: 10000, adc_bits: 16}  # old\n"
    new, previous = apply_changes(
        text, [Change(("axes", "dx", "pot", "counts_per_mm"), 180.5, "n")], "C"
    )
    assert previous == {"axes.dx.pot.counts_per_mm": "absent"}
    assert new == (
        "axes:\n  dx:\n    pot: {counts_at_zero: 10000, adc_bits: 16, counts_per_mm: 180.5}"
        "  # C: counts_per_mm was absent, n\n"
    )
    assert yaml.safe_load(new)["axes"]["dx"]["pot"]["counts_per_mm"] == 180.5


def test_the_axis_choices_of_cts_calibrate_pots_are_the_mover_names():
    from campaign.cli.calibrate import AxisChoice
    from cts_core.kinematics import AXIS_NAMES

    assert [c.value for c in AxisChoice] == [*AXIS_NAMES, "all"]

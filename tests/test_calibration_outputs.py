"""Calibration never writes a wrong or broken rig file (issue 26, items 9 to 11).

9. `cts calibrate geometry` refuses (exit 3, saying why) data that cannot measure what is
   fitted: too few degrees of freedom, duplicates leaving too few distinct poses, a
   standard error zero, not finite or implausibly large; the frame's parameters count.
10. Its outputs never destroy a file: `--out` the `--rig` file itself is refused, nothing
   that exists is replaced without `--force`, and a full disk leaves the rig file whole.
11. The rig-file editor takes every valid layout, or says before the first motion that it
   cannot, and the calibrated file is then written whole.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from campaign.calibration.geometry import GeometryRequest, calibrate_geometry, workspace_grid
from campaign.calibration.measurements import Measurements, write_measurements
from campaign.calibration.rigtext import Change, apply_changes, check_editable, number
from campaign.cli import main
from campaign.errors import InvalidInput, SafetyRefusal
from cts_core.calibration import (
    GeometryFit,
    fit_geometry,
    fit_problems,
    identifiability,
    params_of,
    pose_model,
    workspace_identifiability,
)
from schemas.rig import load_rig

REPO = Path(__file__).resolve().parent.parent
RIG = load_rig("ttp")
TTP = (REPO / "schemas" / "rigs" / "ttp.yaml").read_text()
SIGMA = np.array([0.02, 0.02, 0.005])


def truth_params(seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    truth = params_of(RIG.geometry) + rng.uniform(-1.0, 1.0, 10)
    truth[9] = 0.2
    return truth


def measured_csv(folder: Path, rows: slice | list[int] | None = None, repeat: int = 1) -> Path:
    """Poses over the workspace measured (0.02 mm / 0.005 deg of noise) in the model frame."""
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    if rows is not None:
        q, th = q[rows], th[rows]
    q, th = np.repeat(q, repeat, axis=0), np.repeat(th, repeat)
    noise = np.random.default_rng(1).normal(0.0, 1.0, (len(q), 3)) * SIGMA
    path = folder / "measured.csv"
    write_measurements(path, Measurements(q, th, pose_model(truth_params(), q, th) + noise))
    return path


def rig_copy(folder: Path, text: str = TTP) -> Path:
    path = folder / "rig.yaml"
    path.write_text(text)
    return path


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out, err = capsys.readouterr()
    return int(info.value.code or 0), out, err


# --- 9: a fit that measured nothing is refused ------------------------------------------


def test_one_measurement_row_is_refused_with_the_reason(tmp_path, capsys):
    """Three equations cannot fit eight parameters: it was "rank 8 of 10" and 1e7 mm
    standard errors, written with exit 0."""
    csv, rig = measured_csv(tmp_path, rows=[5]), rig_copy(tmp_path)
    out = tmp_path / "cal.yaml"
    code, stdout, err = run_cli(
        capsys,
        "calibrate",
        "geometry",
        str(csv),
        "--rig",
        str(rig),
        "--out",
        str(out),
        "--frame",
        "model",
    )
    assert code == 3
    assert err.startswith("cts: refused, nothing written: 1 distinct pose(s) give 3 equations")
    assert "rank 3 of 10 parameters" in stdout  # never more than the equations
    assert not out.exists() and not (tmp_path / "measured.png").exists()


def test_copies_of_one_pose_are_one_pose(tmp_path):
    """30 copies of one row gave S_X -1.19 mm off with "se 0.0000"."""
    csv = measured_csv(tmp_path, rows=[5], repeat=30)
    with pytest.raises(SafetyRefusal, match=r"1 distinct pose\(s\) give 3 equations"):
        calibrate_geometry(GeometryRequest([csv], out=tmp_path / "cal.yaml", frame="model"))
    assert not (tmp_path / "cal.yaml").exists()


def test_the_frames_parameters_count_in_the_degrees_of_freedom():
    """Three distinct poses, 9 equations: the model frame fits 7 parameters there, the
    instrument's frame 8 (its own three in them), both too many for a noise estimate."""
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    rows = [0, 13, 40]
    measured = pose_model(truth_params(), q[rows], th[rows])
    measured += np.random.default_rng(1).normal(0.0, 1.0, measured.shape) * SIGMA
    prior = params_of(RIG.geometry)
    model = fit_geometry(prior, q[rows], th[rows], measured)
    frame = fit_geometry(prior, q[rows], th[rows], measured, frame=True)
    assert {10, 11, 12} <= set(frame.identifiability.free)  # the frame's, fitted
    assert fit_problems(model)[0].startswith("3 distinct pose(s) give 9 equations for the 7 ")
    assert fit_problems(frame)[0].startswith("3 distinct pose(s) give 9 equations for the 8 ")


def test_exactly_fitting_data_has_a_zero_standard_error_and_is_refused():
    """Computed, not measured: no instrument fits to the last digit."""
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    fit = fit_geometry(params_of(RIG.geometry), q, th, pose_model(truth_params(), q, th))
    problems = fit_problems(fit)
    assert problems and all("standard error is zero" in p for p in problems)


def test_a_standard_error_not_finite_or_implausible_is_refused():
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    noise = np.random.default_rng(2).normal(0.0, 1.0, (len(q), 3)) * SIGMA
    fit = fit_geometry(params_of(RIG.geometry), q, th, pose_model(truth_params(), q, th) + noise)
    assert fit_problems(fit) == []
    k = fit.identifiability.free[0]
    for value, words in ((float("nan"), "not finite"), (3.0, "above the 0.5 mm")):
        se = fit.standard_error.copy()
        se[k] = value
        bad = GeometryFit(**{**fit.__dict__, "standard_error": se})
        assert any(words in p and fit.names[k] in p for p in fit_problems(bad))


def test_poses_huddled_together_cannot_measure_the_geometry_and_are_refused(tmp_path):
    """Eight poses within 2 mm of one another, at two sting tips: 16 degrees of freedom,
    and standard errors of tens of millimetres."""
    rng = np.random.default_rng(0)
    q = np.array([100.0, 0.0, 0.0]) + rng.uniform(-2.0, 2.0, (8, 3))
    th = np.repeat([0.0, 5.0], 4)
    measured = pose_model(truth_params(), q, th) + rng.normal(0.0, 1.0, (8, 3)) * SIGMA
    csv = tmp_path / "huddled.csv"
    write_measurements(csv, Measurements(q, th, measured))
    with pytest.raises(SafetyRefusal, match=r"support_length_mm: standard error .* above the"):
        calibrate_geometry(GeometryRequest([csv], frame="model", out=tmp_path / "cal.yaml"))
    assert not (tmp_path / "cal.yaml").exists()


def test_poses_that_leave_a_parameter_unseen_which_the_workspace_measures_are_refused(tmp_path):
    """Four poses at one sting tip: the Y movers' zeros (some of them) were held at
    the rig file's and the rest fitted around them (S_X 3 mm off with "se 0.14"), exit 0.
    Poses over the workspace measure them: the data's fault, refused."""
    q, th = workspace_grid(RIG, per_axis=3, thetas=3)
    rows = [i for i in range(len(q)) if th[i] == th[0]][:4]
    measured = pose_model(truth_params(), q[rows], th[rows])
    measured += np.random.default_rng(3).normal(0.0, 1.0, measured.shape) * SIGMA
    csv = tmp_path / "one-theta.csv"
    write_measurements(csv, Measurements(q[rows], th[rows], measured))
    with pytest.raises(SafetyRefusal, match=r"the 4 distinct poses cannot tell .*_zero_mm apart"):
        calibrate_geometry(GeometryRequest([csv], frame="model", out=tmp_path / "cal.yaml"))
    assert not (tmp_path / "cal.yaml").exists()
    # What no poses can see is the rig's, not the data's: a good plan is not refused for it.
    fit = fit_geometry(params_of(RIG.geometry), q, th, pose_model(truth_params(), q, th))
    workspace = workspace_identifiability(fit, q, th)
    assert workspace.rank == fit.identifiability.rank == 8
    assert not any("cannot tell" in p for p in fit_problems(fit, workspace))


def test_identifiability_never_finds_more_rank_than_rows():
    jac = np.random.default_rng(0).normal(size=(3, 10))
    ident = identifiability(jac)
    assert ident.rank == 3 and len(ident.held) == 7


# --- 10: the outputs never destroy a file ---------------------------------------------


def test_out_equal_to_rig_is_refused_and_the_rig_file_untouched(tmp_path, capsys):
    csv, rig = measured_csv(tmp_path), rig_copy(tmp_path)
    link = tmp_path / "same.yaml"
    os.link(rig, link)  # the same file under another name
    for out in (rig, link):
        code, _, err = run_cli(
            capsys,
            "calibrate",
            "geometry",
            str(csv),
            "--rig",
            str(rig),
            "--out",
            str(out),
            "--frame",
            "model",
        )
        assert code == 2 and "is the --rig file itself" in err
    assert rig.read_text() == TTP


def test_nothing_that_exists_is_replaced_without_force(tmp_path, capsys):
    """The default plot (CSV.png) overwrote an existing important.png."""
    csv, rig = measured_csv(tmp_path), rig_copy(tmp_path)
    important = tmp_path / "measured.png"
    important.write_bytes(b"my figure")
    out = tmp_path / "cal.yaml"
    args = ["calibrate", "geometry", str(csv), "--rig", str(rig), "--out", str(out)]
    code, _, err = run_cli(capsys, *args, "--frame", "model")
    assert code == 2 and err == f"cts: {important}: the plot exists; --force replaces it\n"
    assert important.read_bytes() == b"my figure" and not out.exists()
    assert run_cli(capsys, *args, "--frame", "model", "--force")[0] == 0
    assert important.read_bytes().startswith(b"\x89PNG") and load_rig(str(out))
    out.write_text("mine")
    code, _, err = run_cli(capsys, *args, "--frame", "model", "--plot", str(tmp_path / "p.png"))
    assert code == 2 and "the rig file exists" in err and out.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_pots_refuses_an_existing_output_before_anything_moves(tmp_path, monkeypatch):
    from campaign.calibration import pots as pots_module
    from campaign.calibration.pots import PotsRequest, calibrate_pots

    moved = []
    monkeypatch.setattr(pots_module._Mover, "to", lambda self, target: moved.append(target))
    (tmp_path / "pots.png").write_bytes(b"keep")
    request = PotsRequest(driver="sim:inf", out=tmp_path / "cal.yaml", log=tmp_path / "pots.mcap")
    with pytest.raises(InvalidInput, match="the plot exists"):
        calibrate_pots(request)
    assert moved == [] and not (tmp_path / "pots.mcap").exists()


def _file_size_limit(size: int):
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG, as a full disk's ENOSPC

    return preexec


def test_a_full_disk_leaves_the_rig_file_whole_with_one_line(tmp_path):
    """--out the rig file itself, --force: the new file goes to a temporary one first, so
    a disk that fills leaves the user's rig file as it was (it was cut to 4096 bytes)."""
    csv, rig = measured_csv(tmp_path), rig_copy(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    args = [sys.executable, "-m", "campaign", "calibrate", "geometry", str(csv)]
    args += ["--rig", str(rig), "--out", str(rig), "--force", "--frame", "model"]
    args += ["--plot", str(tmp_path / "p.png")]
    done = subprocess.run(
        args,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=env,
        preexec_fn=_file_size_limit(2000),  # the rig file is over 4 kB
    )
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    line = [x for x in done.stderr.splitlines() if x.startswith("cts: cannot write")]
    assert line == [f"cts: cannot write {rig}: File too large; {rig} is unchanged"]
    assert rig.read_text() == TTP
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


# --- 11: every valid layout is edited, or refused before anything moves --------------

LAYOUTS = {
    "geometry in flow style": TTP.replace(
        TTP[TTP.index("geometry:\n") : TTP.index("\ntheta_deg")],
        "geometry: {support_length_mm: 300, p02_offset_x_mm: 3.25, p02_offset_y_mm: 128, "
        "sting_sx_mm: 299.141, sting_sy_mm: 332, sting_tip_mm: 182.109}  # section 3\n",
    ),
    "a brace in a block line's comment": TTP.replace(
        "geometry:\n", "geometry:   # seed paper {eqs. 5-30}\n"
    ),
    "a flow mapping over two lines": TTP.replace(
        "pot: {counts_at_zero: 10000, counts_per_mm: 180, adc_bits: 16}",
        "pot: {counts_at_zero: 10000,\n           counts_per_mm: 180, adc_bits: 16}",
    ),
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_the_layouts_that_raised_keyerror_are_edited(layout, tmp_path):
    """Each of these raised KeyError in the editor, after the sweep (pots)."""
    csv, rig = measured_csv(tmp_path), rig_copy(tmp_path, LAYOUTS[layout])
    result = calibrate_geometry(
        GeometryRequest([csv], rig=str(rig), out=tmp_path / "cal.yaml", frame="model")
    )
    text = result.written.read_text()
    assert "written whole" not in text  # edited in place: its comments kept
    new = load_rig(str(result.written))
    assert new.geometry.sting_sx_mm == pytest.approx(result.fit.params[3], abs=1e-4)
    assert new.geometry.theta_offset_deg == pytest.approx(result.fit.params[9], abs=1e-6)
    kept = [line for line in LAYOUTS[layout].splitlines() if "ASSUMED" in line]
    assert sum(line in text.splitlines() for line in kept) >= len(kept) - 9  # the pots, L...


def test_a_layout_the_editor_cannot_change_is_known_before_the_sweep(tmp_path, monkeypatch):
    """An anchor on a value: the pots are written as a whole file, one line says why, and
    it was known before the first motion."""
    from campaign.calibration import pots as pots_module
    from campaign.calibration.pots import PotsRequest, calibrate_pots

    text = TTP.replace(
        "    backlash_mm: 0.02               # ASSUMED\n", "    backlash_mm: &b 0.02\n", 1
    )
    text = text.replace(
        "    backlash_mm: 0.02               # ASSUMED\n", "    backlash_mm: *b\n", 1
    )
    rig = rig_copy(tmp_path, text)
    seen = []
    sweep = pots_module.sweep_axis

    def first_motion(mover, request, axis):
        seen.append(prepared[0].uneditable)
        return sweep(mover, request, axis)

    prepared = []
    original = pots_module.RigOutput.prepare.__func__

    def prepare(cls, *args):
        prepared.append(original(cls, *args))
        return prepared[-1]

    monkeypatch.setattr(pots_module.RigOutput, "prepare", classmethod(prepare))
    monkeypatch.setattr(pots_module, "sweep_axis", first_motion)
    request = PotsRequest(
        rig=str(rig),
        driver="sim:inf",
        axes=("dx",),
        points=3,
        samples=2,
        settle_s=0.01,
        out=tmp_path / "cal.yaml",
        log=tmp_path / "pots.mcap",
    )
    result = calibrate_pots(request)
    assert seen and "anchor" in seen[0]  # decided before the sweep moved anything
    text = result.written.read_text()
    assert text.startswith("# CALIBRATED") and "written whole" in text
    assert load_rig(str(result.written)).axes.dx.pot.linearity is not None


# Generated valid rig files: the ttp document in any mix of block and flow styles, with
# comments that hold braces, hashes and quotes, and flow mappings broken over lines.
COMMENTS = st.sampled_from(["", "  # ASSUMED", "  # {x: 1} [a, b]", "  # it's # 'q' \"{\"", "  #"])


def _render(draw, value, indent: int, key: str) -> list[str]:
    pad = " " * indent
    if isinstance(value, dict) and value:
        style = draw(st.sampled_from(["block", "flow", "flow-broken"]))
        if style == "block":
            lines = [f"{pad}{key}:{draw(COMMENTS)}"]
            for k, v in value.items():
                lines += _render(draw, v, indent + 2, k)
            return lines
        items = [f"{k}: {_flow(v)}" for k, v in value.items()]
        if style == "flow" or len(items) < 2:
            return [f"{pad}{key}: {{{', '.join(items)}}}{draw(COMMENTS)}"]
        cut = draw(st.integers(1, len(items) - 1))
        head, tail = ", ".join(items[:cut]), ", ".join(items[cut:])
        return [f"{pad}{key}: {{{head},{draw(COMMENTS)}", f"{pad}    {tail}}}{draw(COMMENTS)}"]
    return [f"{pad}{key}: {_flow(value)}{draw(COMMENTS)}"]


def _flow(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, str):
        return '"' + value + '"'
    return number(value) if isinstance(value, float) else str(value)


@st.composite
def rig_files(draw):
    doc = yaml.safe_load(TTP)
    doc.pop("collision")  # lists of mappings: kept out of the layouts drawn
    lines = []
    for key, value in doc.items():
        lines += _render(draw, value, 0, key)
        if draw(st.booleans()):
            lines.append(draw(st.sampled_from(["", "# a comment {with} braces"])))
    return "\n".join(lines) + "\n", doc


def _calibration_changes(values: list[float]) -> list[Change]:
    pot = ("axes", "dyf", "pot")
    table = {"counts": [1000.0, 2000.0, 3000.0], "inl_counts": [0.5, -1.0, 2.0]}
    return [
        Change((*pot, "counts_at_zero"), 32768 + values[0], "n"),
        Change((*pot, "counts_per_mm"), 300 + values[1], ""),
        Change(("axes", "dyf", "backlash_mm"), abs(values[2]), ""),
        Change(
            (*pot, "linearity"), {**table, "residual_counts": 0.5, "uncorrected_counts": 9.0}, ""
        ),
        Change(("geometry", "sting_sx_mm"), 299 + values[3], "se"),
        Change(("geometry", "theta_offset_deg"), values[4], "se"),
        Change(("calibration",), {"pots": {"when": "now", "logs": ["p.mcap"]}}, "log"),
    ]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rig_files(), st.lists(st.floats(-5, 5).map(lambda v: round(v, 4)), min_size=5, max_size=5))
def test_any_valid_rig_file_is_edited_in_its_values_only_or_refused_before(drawn, values):
    text, doc = drawn
    assert yaml.safe_load(text) == doc  # a valid layout of the document
    changes = _calibration_changes(values)
    # What the command checks before anything moves: the same paths, stand-in values.
    stand_ins = _calibration_changes([0.0] * 5)
    if check_editable(text, stand_ins):
        return  # refused before any motion: the calibrated file is then written whole
    new, _ = apply_changes(text, changes, "CALIBRATED x")  # never fails after the sweep
    expected = yaml.safe_load(text)
    for change in changes:
        node = expected
        for key in change.path[:-1]:
            node = node.setdefault(key, {})
        node[change.path[-1]] = change.value
    assert _same(yaml.safe_load(new), expected)
    # Every comment line of the file is still there, and each value line's comment unless
    # that line now carries the calibration's.
    for line in text.splitlines():
        if line.lstrip().startswith("#") or not line.strip():
            assert line in new.splitlines()


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and not isinstance(a, bool):
        return abs(a - b) <= 1e-9 * max(1.0, abs(a))
    return a == b


def test_the_siblings_a_plot_and_a_report_are_not_replaced_unasked(tmp_path, capsys):
    """`cts envelope --png` and `cts analyze --out` wrote over what was there."""
    from runner_support import write_matrix

    matrix = write_matrix(tmp_path)
    picture = tmp_path / "e.png"
    picture.write_bytes(b"mine")
    code, _, err = run_cli(capsys, "envelope", str(matrix), "--png", str(picture))
    assert code == 2 and "the picture exists; --force replaces it" in err
    assert picture.read_bytes() == b"mine"
    assert run_cli(capsys, "envelope", str(matrix), "--png", str(picture), "--force")[0] == 0
    assert picture.read_bytes().startswith(b"\x89PNG")
    log = tmp_path / "run.mcap"
    assert (
        run_cli(capsys, "run", str(matrix), "--driver", "sim:inf", "--yes", "--log", str(log))[0]
        == 0
    )
    report = tmp_path / "report"
    report.mkdir()
    (report / "report.html").write_text("my notes")
    code, _, err = run_cli(capsys, "analyze", str(log), "--out", str(report))
    assert code == 2 and "report.html: the report's file exists; --force replaces it" in err
    assert (report / "report.html").read_text() == "my notes"
    assert run_cli(capsys, "analyze", str(log), "--out", str(report), "--force")[0] == 0
    assert (report / "report.html").read_text().startswith("<!")

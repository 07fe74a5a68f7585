"""`cts calibrate geometry` and `cts calibrate plan-geometry` (docs/calibration.md).

The geometry fit takes external measurements of the model pose at known mover
displacements and fits the rig's geometry (L, the P0.2 offsets, S_X, S_Y,
S_T), the three mover zero offsets and the sting tip's theta offset
(`cts_core.calibration.fit_geometry`). The mover zero offsets go into the
rig file as the potentiometers' `counts_at_zero` (the step counts are
referenced on the potentiometers, so that is where a mover's zero lives);
the theta offset as `geometry.theta_offset_deg`.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from campaign import output
from campaign.calibration.rigtext import Change, apply_changes, stamp, write_checked
from campaign.errors import InvalidInput
from cts_core.calibration import (
    PARAM_NAMES,
    ZERO_PARAMS,
    GeometryFit,
    fit_geometry,
    optimal_design,
    params_of,
    pose_jacobian,
    pose_model,
)
from cts_core.gate import check_moves
from cts_core.kinematics import AXIS_NAMES, MOVER_FIELDS_MM, forward
from cts_core.limits import check_movers
from cts_core.rig import Rig

COLUMNS = (*MOVER_FIELDS_MM, "theta_deg", "x_mm", "y_mm", "alpha_deg")
SIGMA = (0.02, 0.02, 0.005)  # the instrument's default noise: x, y (mm), alpha (deg)


@dataclass(frozen=True)
class Measurements:
    movers_mm: np.ndarray  # (N, 3)
    theta_deg: np.ndarray  # (N,)
    pose: np.ndarray  # (N, 3): x_mm, y_mm, alpha_deg


def read_measurements(path: Path) -> Measurements:
    """The CSV: a header naming at least COLUMNS, one measurement a row."""
    from schemas.files import MAX_YAML_BYTES, FileRefused, read_bounded_text

    try:
        text = read_bounded_text(path, MAX_YAML_BYTES)
    except (FileRefused, OSError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"{path}: {exc}") from None
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise InvalidInput(f"{path}:1: missing columns {', '.join(missing)}")
    rows = []
    for line, row in enumerate(reader, start=2):
        try:
            values = [float(row[c]) for c in COLUMNS]
        except (TypeError, ValueError):
            raise InvalidInput(f"{path}:{line}: every column must be a number") from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidInput(f"{path}:{line}: every value must be finite")
        rows.append(values)
    if not rows:
        raise InvalidInput(f"{path}: no measurements")
    a = np.array(rows)
    return Measurements(a[:, :3], a[:, 3], a[:, 4:])


def write_measurements(path: Path, m: Measurements) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for q, t, p in zip(m.movers_mm, m.theta_deg, m.pose, strict=True):
            w.writerow([f"{v:.6f}" for v in (*q, t, *p)])


def workspace_grid(
    rig: Rig, per_axis: int = 7, thetas: int = 3, end_margin_mm: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Mover rows and thetas over the workspace (strokes less `end_margin_mm` at each end,
    rail, theta range), limits-checked."""
    axes = list(rig.axes)
    grids = [
        np.linspace(a.stroke_mm.min + end_margin_mm, a.stroke_mm.max - end_margin_mm, per_axis)
        for a in axes
    ]
    th = np.linspace(rig.theta_deg.min, rig.theta_deg.max, thetas)
    q = np.array(np.meshgrid(*grids, th, indexing="ij")).reshape(4, -1).T
    refusals = check_movers(rig.workspace, q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    keep = np.array([r is None for r in refusals])
    return q[keep, :3], q[keep, 3]


def clear_candidates(
    rig: Rig, per_axis: int, thetas: int, end_margin_mm: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Workspace poses clear of the collision envelope (each checked where it stands)."""
    q, th = workspace_grid(rig, per_axis, thetas, end_margin_mm)
    checks = check_moves(rig, q, q, th)
    keep = np.array([c.ok for c in checks])
    return q[keep], th[keep]


# --- the fit ---------------------------------------------------------------------------------


@dataclass
class GeometryRequest:
    csv: Path
    rig: str = "ttp"
    out: Path | None = None
    plot: Path | None = None
    sigma: tuple[float, float, float] = SIGMA


@dataclass
class GeometryResult:
    fit: GeometryFit
    rig_text: str
    written: Path | None
    plot: Path | None
    data_rms_before: tuple[float, float]  # position (mm), alpha (deg)
    data_rms_after: tuple[float, float]
    workspace_change: tuple[float, float]  # RMS old model minus fitted, over the workspace
    workspace_sigma: tuple[float, float]  # RMS 1-sigma of the fitted pose, over the workspace
    points: int


def _rms(residual: np.ndarray) -> tuple[float, float]:
    position = float(np.sqrt(np.mean(residual[:, 0] ** 2 + residual[:, 1] ** 2)))
    return position, float(np.sqrt(np.mean(residual[:, 2] ** 2)))


def _propagated_sigma(
    fit: GeometryFit,
    measured: Measurements,
    sigma: tuple[float, float, float],
    q: np.ndarray,
    th: np.ndarray,
) -> tuple[float, float]:
    """RMS over (q, th) of the fitted pose's 1-sigma, from the fit's covariance."""
    free = list(fit.identifiability.free)
    w = 1.0 / np.asarray(sigma)
    jw = pose_jacobian(fit.params, measured.movers_mm, measured.theta_deg) * w[None, :, None]
    jw = jw.reshape(-1, len(fit.params))[:, free]
    dof = max(jw.shape[0] - len(free), 1)
    chi2 = float(np.sum((fit.residual_after * w) ** 2))
    cov = np.linalg.inv(jw.T @ jw) * (chi2 / dof)
    jac = pose_jacobian(fit.params, q, th)[:, :, free]
    var = np.einsum("nki,ij,nkj->nk", jac, cov, jac)
    return float(np.sqrt(np.mean(var[:, 0] + var[:, 1]))), float(np.sqrt(np.mean(var[:, 2])))


def geometry_changes(rig: Rig, fit: GeometryFit) -> list[Change]:
    changes = []
    free = set(fit.identifiability.free)
    for k, name in enumerate(PARAM_NAMES):
        if k not in free:
            continue
        se = fit.standard_error[k]
        if name in ZERO_PARAMS:
            axis = AXIS_NAMES[ZERO_PARAMS.index(name)]
            pot = list(rig.axes)[AXIS_NAMES.index(axis)].pot
            # The mover's zero moves by z: its counts at zero by -z * counts_per_mm.
            value = pot.counts_at_zero - fit.params[k] * pot.counts_per_mm
            note = f"mover zero {fit.params[k]:+.4f} mm (se {se:.4f}) from the geometry fit"
            changes.append(Change(("axes", axis, "pot", "counts_at_zero"), round(value, 2), note))
            continue
        digits = 6 if name == "theta_offset_deg" else 4
        unit = "deg" if name.endswith("deg") else "mm"
        changes.append(
            Change(("geometry", name), round(float(fit.params[k]), digits), f"se {se:.4f} {unit}")
        )
    return changes


def calibrate_geometry(request: GeometryRequest) -> GeometryResult:
    from schemas.rig import load_rig_file
    from schemas.source import SourceError

    try:
        spec, _, text = load_rig_file(request.rig)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None
    rig = spec.to_rig()
    m = read_measurements(request.csv)
    prior = params_of(rig.geometry)
    try:
        fit = fit_geometry(prior, m.movers_mm, m.theta_deg, m.pose, request.sigma)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise InvalidInput(f"{request.csv}: the fit failed: {exc}") from None
    q, th = workspace_grid(rig)
    change = pose_model(prior, q, th) - pose_model(fit.params, q, th)
    result = GeometryResult(
        fit=fit,
        rig_text=apply_changes(text, geometry_changes(rig, fit), stamp("geometry"))[0],
        written=None,
        plot=None,
        data_rms_before=_rms(fit.residual_before),
        data_rms_after=_rms(fit.residual_after),
        workspace_change=_rms(change),
        workspace_sigma=_propagated_sigma(fit, m, request.sigma, q, th),
        points=len(m.pose),
    )
    from campaign.calibration.plot import draw_geometry_residuals, pose_labels

    result.plot = request.plot or request.csv.with_suffix(".png")
    labels = pose_labels(m.pose, m.theta_deg)
    draw_geometry_residuals(fit.residual_before, fit.residual_after, labels, result.plot)
    if request.out is not None:
        write_checked(result.rig_text, request.out)
        result.written = request.out
    return result


def geometry_report(result: GeometryResult) -> list[tuple[str, str, str]]:
    fit = result.fit
    ident = fit.identifiability
    rows = [("measurements", str(result.points), f"rank {ident.rank} of {len(PARAM_NAMES)}")]
    for k, name in enumerate(PARAM_NAMES):
        if k in ident.held:
            rows.append((name, f"{fit.params[k]:.4f}", "HELD: the data cannot tell it apart"))
        else:
            delta = fit.params[k] - fit.prior[k]
            rows.append(
                (name, f"{fit.params[k]:.4f}", f"± {fit.standard_error[k]:.4f} ({delta:+.4f})")
            )
    for combo in ident.describe():
        rows.append(("not identifiable", combo, ""))
    b, a = result.data_rms_before, result.data_rms_after
    rows += [
        ("data RMS before", f"{b[0]:.4f} mm", f"{b[1]:.5f} deg"),
        ("data RMS after", f"{a[0]:.4f} mm", f"{a[1]:.5f} deg"),
        (
            "workspace: old rig file off by",
            f"{result.workspace_change[0]:.4f} mm",
            f"{result.workspace_change[1]:.5f} deg (RMS)",
        ),
        (
            "workspace: fitted pose 1-sigma",
            f"{result.workspace_sigma[0]:.4f} mm",
            f"{result.workspace_sigma[1]:.5f} deg (RMS)",
        ),
    ]
    return rows


# --- the plan --------------------------------------------------------------------------------


@dataclass
class PlanRequest:
    rig: str = "ttp"
    count: int = 30
    out: Path | None = None
    criterion: str = "I"
    per_axis: int = 9
    thetas: int = 3
    sigma: tuple[float, float, float] = SIGMA
    # Kept from each stroke end, as `cts calibrate pots` does: before the geometry fit a
    # mover's zero can be mm off (a pot's gain 1 % off, referenced 275 mm from zero, is 2.75
    # mm), which at a stroke end runs the carriage onto its limit switch; and `cts run`'s
    # backlash approach overshoots the target, which at the end is outside the stroke.
    end_margin_mm: float = 5.0


@dataclass
class PlanResult:
    movers_mm: np.ndarray
    theta_deg: np.ndarray
    pose: np.ndarray
    matrix_text: str
    written: Path | None
    held: tuple[str, ...]


def plan_geometry(request: PlanRequest) -> PlanResult:
    from schemas.rig import BUILTIN_DIR, load_rig_file
    from schemas.source import SourceError

    try:
        spec, rig_path, _ = load_rig_file(request.rig)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None
    rig = spec.to_rig()
    q, th = clear_candidates(rig, request.per_axis, request.thetas, request.end_margin_mm)
    prior = params_of(rig.geometry)
    # The matrix names its rig: a built-in by name, a file by its absolute path.
    rig_ref = request.rig if rig_path.parent == BUILTIN_DIR else str(rig_path.resolve())
    # Each candidate is clear where it stands, but `cts run` goes from one pose to the next
    # along checked straight paths (and the backlash approach before each): a plan it would
    # refuse is no plan. So the campaign's own planner checks the matrix, and the poses it
    # refuses leave the candidates for the next choice, until it refuses none.
    pool = np.ones(len(q), dtype=bool)
    for _ in range(PLAN_ROUNDS):
        try:
            chosen = np.flatnonzero(pool)[
                optimal_design(
                    prior, q[pool], th[pool], request.count, request.criterion, request.sigma
                )
            ]
        except ValueError as exc:
            raise InvalidInput(f"cannot plan: {exc}") from None
        chosen = chosen[np.lexsort((q[chosen, 0], th[chosen]))]
        pose = forward(q[chosen, 0], q[chosen, 1], q[chosen, 2], th[chosen], rig.geometry)
        poses = np.column_stack((pose.x_mm, pose.y_mm, pose.alpha_deg))
        text = _matrix(rig, rig_ref, q[chosen], th[chosen], poses, request)
        refused = _refused_rows(text, rig)
        if not refused:
            break
        pool[chosen[refused]] = False
    else:
        raise InvalidInput(
            f"cannot plan: after {PLAN_ROUNDS} choices `cts run` still refuses some paths "
            "between the poses; ask for fewer (--count) or change the park position"
        )
    from cts_core.calibration import identifiability

    jac = pose_jacobian(prior, q[chosen], th[chosen]).reshape(-1, len(prior))
    held = tuple(PARAM_NAMES[k] for k in identifiability(jac).held)
    result = PlanResult(q[chosen], th[chosen], poses, text, None, held)
    if request.out is not None:
        request.out.write_text(text)
        result.written = request.out
    return result


PLAN_ROUNDS = 40  # choices of poses before plan-geometry gives up on a plan `cts run` takes


def _refused_rows(text: str, rig: Rig) -> list[int]:
    """The rows (in the matrix's order) that `cts run` would refuse: points it cannot reach
    along checked paths, and the last point of a run whose way back to park is unsafe."""
    import re
    import tempfile

    from campaign.planning import plan_matrix
    from schemas.expand import load_matrix

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "poses.yaml"
        path.write_text(text)
        plan = plan_matrix(load_matrix(path), rig)
    refused = [k for k, p in enumerate(plan.points) if not p.ok]
    for problem in plan.park_problems:
        m = re.match(r"run (\S+),", problem)
        runs = [k for k, p in enumerate(plan.points) if m and p.point.run == m.group(1)]
        refused += runs[-1:]
    return sorted(set(refused))


def _matrix(
    rig: Rig, rig_ref: str, q: np.ndarray, th: np.ndarray, poses: np.ndarray, req: PlanRequest
) -> str:
    mach = rig.mach.min
    pressure = min(max(1.0, rig.pressure_bar.min), rig.pressure_bar.max)
    lines = [
        "# Poses to measure for `cts calibrate geometry` (cts calibrate plan-geometry):",
        f"# {len(q)} mover positions chosen {req.criterion}-optimally among the poses clear of",
        "# the envelope. Visit them with `cts run`, measure the model pose with the external",
        "# instrument at each, and write one CSV row per point:",
        "#   " + ",".join(COLUMNS),
        "# with the movers as planned (given on each line) and the pose as measured.",
        "campaign: geometry-calibration",
        f"rig: {rig_ref}",
        "defaults:",
        "  settle_s: 1.0",
        "  tolerance: {position_mm: 5, alpha_deg: 1}  # the rig is not calibrated yet",
        "runs:",
    ]
    for k, theta in enumerate(sorted(set(th.tolist()))):
        lines += [
            f"  - id: G{k + 1:02d}",
            f"    mach: {mach:g}  # wind off; any value in the rig's range",
            f"    pressure_bar: {pressure:g}",
            f"    theta_deg: {theta:g}",
            "    points:",
        ]
        for i in np.flatnonzero(th == theta):
            x, y, a = poses[i]
            dx, dyf, dym = q[i]
            lines.append(
                f"      - {{x_mm: {x:.4f}, y_mm: {y:.4f}, alpha_deg: {a:.5f}}}"
                f"  # dx {dx:g}, dyf {dyf:g}, dym {dym:g}"
            )
    return "\n".join(lines) + "\n"


def print_plan(result: PlanResult) -> None:
    output.message(
        f"cts: {len(result.pose)} poses planned"
        + (f", written to {result.written}" if result.written else "")
        + (f"; never identifiable: {', '.join(result.held)}" if result.held else "")
    )

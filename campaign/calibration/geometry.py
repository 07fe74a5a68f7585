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

import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from campaign import output
from campaign.calibration.measurements import (
    COLUMNS,
    SIGMA,
    read_measurements,
)
from campaign.calibration.outputs import RigOutput
from campaign.calibration.rigtext import Change, stamp
from campaign.errors import InvalidInput, SafetyRefusal
from campaign.files import check_outputs, write_whole
from cts_core.calibration import (
    PARAM_NAMES,
    ZERO_PARAMS,
    GeometryFit,
    fit_geometry,
    fit_problems,
    optimal_design,
    params_of,
    pose_jacobian,
    pose_model,
    reference_rows,
    workspace_identifiability,
)
from cts_core.gate import check_moves
from cts_core.kinematics import AXIS_NAMES, forward
from cts_core.limits import check_movers
from cts_core.rig import Rig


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

FRAMES = ("instrument", "model")


@dataclass
class GeometryRequest:
    measurements: list[Path]  # CSVs and logs (`instrument` readings)
    rig: str = "ttp"
    out: Path | None = None
    plot: Path | None = None
    sigma: tuple[float, float, float] = SIGMA
    # "instrument": the instrument reads in a frame of its own, fitted with the rig; "model":
    # it reads in the model frame itself (origin P_M at rest, X downstream, Y up).
    frame: str = "instrument"
    force: bool = False  # replace an existing output
    # Reference marks (instrument's reading, model-frame position), which tie an instrument
    # frame's offset, and the reading's sigma (None: the instrument's, `sigma`).
    references: list[Reference] = field(default_factory=list)
    reference_sigma_mm: float | None = None


@dataclass(frozen=True)
class Reference:
    """A mark whose model-frame position is known, as the instrument read it (mm)."""

    instrument_mm: tuple[float, float]
    model_mm: tuple[float, float]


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
    frame: str = "instrument"
    # The same as the instrument sees it (its frame's fitted parameters with the rig's): the
    # instrument frame's fit predicts its readings far better than the rig alone its poses.
    seen_sigma: tuple[float, float] | None = None
    hints: list[str] = field(default_factory=list)


def _rms(residual: np.ndarray) -> tuple[float, float]:
    position = float(np.sqrt(np.mean(residual[:, 0] ** 2 + residual[:, 1] ** 2)))
    return position, float(np.sqrt(np.mean(residual[:, 2] ** 2)))


def rig_covariance(fit: GeometryFit) -> tuple[list[int], np.ndarray]:
    """The rig parameters the fit moved (indices of PARAM_NAMES) and their covariance: the
    part of the fit's that the rig file keeps (the frame's is the instrument's, not the
    rig's), in the rig file's terms (the Y zeros each, where their difference was fitted)."""
    free = list(fit.identifiability.free)
    keep = [k for k, p in enumerate(free) if p < len(PARAM_NAMES)]
    moves = fit.to_rig[: len(PARAM_NAMES), [free[k] for k in keep]]  # (10, fitted)
    idx = [k for k in range(len(PARAM_NAMES)) if np.any(moves[k])]
    cov = moves[idx] @ fit.covariance[np.ix_(keep, keep)] @ moves[idx].T
    return idx, np.asarray(cov, dtype=np.float64)


def _propagated_sigma(
    fit: GeometryFit, q: np.ndarray, th: np.ndarray, seen: bool = False
) -> tuple[float, float]:
    """RMS over (q, th) of the fitted pose's 1-sigma, from the fit's covariance: in the
    model frame (the rig's own parameters), or `seen` by the instrument (with its frame's)."""
    if seen:
        free = list(fit.identifiability.free)
        jac = fit.jacobian(q, th)[:, :, free]
        cov = fit.covariance
    else:
        idx, cov = rig_covariance(fit)
        jac = pose_jacobian(fit.rig_params, q, th)[:, :, idx]
    var = np.einsum("nki,ij,nkj->nk", jac, cov, jac)
    return float(np.sqrt(np.mean(var[:, 0] + var[:, 1]))), float(np.sqrt(np.mean(var[:, 2])))


def geometry_changes(rig: Rig, fit: GeometryFit) -> list[Change]:
    """The fitted values on their lines: the geometry, and each fitted mover zero z (from the
    zeros' mean and difference where those were fitted) as its potentiometer's
    counts_at_zero - z * counts_per_mm."""
    changes = []
    idx, cov = rig_covariance(fit)
    zeros = fit.rig_params
    for i, k in enumerate(idx):
        name = PARAM_NAMES[k]
        se = math.sqrt(max(float(cov[i, i]), 0.0))
        if name in ZERO_PARAMS:
            axis = AXIS_NAMES[ZERO_PARAMS.index(name)]
            pot = list(rig.axes)[AXIS_NAMES.index(axis)].pot
            # The mover's zero moves by z: its counts at zero by -z * counts_per_mm.
            value = pot.counts_at_zero - zeros[k] * pot.counts_per_mm
            how = " (with the tilt zero)" if "tilt_zero_mm" in fit.names else ""
            note = f"mover zero {zeros[k]:+.4f} mm (se {se:.4f}){how} from the geometry fit"
            changes.append(Change(("axes", axis, "pot", "counts_at_zero"), round(value, 2), note))
            continue
        digits = 6 if name == "theta_offset_deg" else 4
        unit = "deg" if name.endswith("deg") else "mm"
        changes.append(
            Change(("geometry", name), round(float(zeros[k]), digits), f"se {se:.4f} {unit}")
        )
    return changes


def geometry_record(
    fit: GeometryFit, request: GeometryRequest, when: str, sigma: tuple[float, float, float]
) -> dict[str, Any]:
    """The calibration record's `geometry` (docs/rig-file.md)."""
    idx, cov = rig_covariance(fit)
    after = _rms(fit.residual_after)
    names = fit.names
    held = [names[k] for k in fit.identifiability.held]
    record: dict[str, Any] = {
        "when": when,
        "logs": [str(p) for p in request.measurements],
        "frame": request.frame,
        "points": len(fit.residual_after),
        "sigma": {"position_mm": sigma[0], "alpha_deg": sigma[2]},
        "rms_after": {"position_mm": round(after[0], 5), "alpha_deg": round(after[1], 6)},
        "origin_measured": fit.origin_measured,
    }
    if fit.frame:
        f, se = fit.params[len(PARAM_NAMES) :], fit.standard_error[len(PARAM_NAMES) :]
        record["transform"] = {
            "x_mm": round(float(f[0]), 5),
            "y_mm": round(float(f[1]), 5),
            "rotation_deg": round(float(f[2]), 7),
            "se_x_mm": round(float(se[0]), 5),
            "se_y_mm": round(float(se[1]), 5),
            "se_rotation_deg": round(float(se[2]), 7),
        }
    if len(fit.references):
        record["references"] = [
            {
                "instrument_mm": [float(r[0]), float(r[1])],
                "model_mm": [float(r[2]), float(r[3])],
                "sigma_mm": fit.reference_sigma_mm,
            }
            for r in fit.references
        ]
    record["held"] = held
    record["parameters"] = [PARAM_NAMES[k] for k in idx]
    # 12 digits: in an instrument frame without a reference it is singular (the zeros move
    # together), and 6 would round it indefinite.
    record["covariance"] = [[float(f"{v:.12g}") for v in row] for row in cov]
    return record


def _stand_ins(rig: Rig, request: GeometryRequest) -> list[Change]:
    """The changes a fit makes, the rig file's values standing in (tried before fitting)."""
    prior = params_of(rig.geometry)
    values = [
        Change(("geometry", name), float(prior[k]), "")
        for k, name in enumerate(PARAM_NAMES)
        if name not in ZERO_PARAMS
    ]
    values += [
        Change(("axes", a, "pot", "counts_at_zero"), list(rig.axes)[i].pot.counts_at_zero, "")
        for i, a in enumerate(AXIS_NAMES)
    ]
    record = {
        "when": "now",
        "logs": ["x"],
        "frame": request.frame,
        "points": 1,
        "sigma": {"position_mm": 0.0, "alpha_deg": 0.0},
        "rms_after": {"position_mm": 0.0, "alpha_deg": 0.0},
        "origin_measured": True,
        "held": ["x"],
        "parameters": ["x"],
        "covariance": [[0.0]],
    }
    return [*values, Change(("calibration", "geometry"), record, "")]


def calibrate_geometry(request: GeometryRequest) -> GeometryResult:
    """The fit (refused, exit 3, when the data cannot measure what is fitted: issue 26), the
    calibrated rig file, the plot."""
    from schemas.rig import load_rig_file
    from schemas.source import SourceError

    if request.frame not in FRAMES:
        raise InvalidInput(f"--frame {request.frame}: one of {', '.join(FRAMES)}")
    if request.references and request.frame == "model":
        raise InvalidInput(
            "--reference ties an instrument's own frame to the model frame; with --frame "
            "model the instrument reads in the model frame already"
        )
    try:
        spec, rig_path, text = load_rig_file(request.rig)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None
    rig = spec.to_rig()
    m = read_measurements(request.measurements, rig)
    plot = request.plot or request.measurements[0].with_suffix(".png")
    rig_output = RigOutput.prepare(
        rig_path, text, request.out, request.force, _stand_ins(rig, request), [("plot", plot)]
    )
    prior = params_of(rig.geometry)
    frame = request.frame == "instrument"
    refs = np.array([(*r.instrument_mm, *r.model_mm) for r in request.references]).reshape(-1, 4)
    ref_sigma = request.reference_sigma_mm or request.sigma[0]
    try:
        fit = fit_geometry(
            prior,
            m.movers_mm,
            m.theta_deg,
            m.pose,
            request.sigma,
            frame=frame,
            references=refs,
            reference_sigma_mm=ref_sigma,
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise InvalidInput(f"{request.measurements[0]}: the fit failed: {exc}") from None
    q, th = workspace_grid(rig)
    change = pose_model(prior, q, th) - pose_model(fit.rig_params, q, th)
    problems = fit_problems(fit, workspace_identifiability(fit, q, th, request.sigma))
    rig_text = ""
    if not problems:
        when = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
        changes = geometry_changes(rig, fit)
        record = geometry_record(fit, request, when, request.sigma)
        changes.append(Change(("calibration", "geometry"), record, f"{len(m.pose)} measurements"))
        rig_text = rig_output.render(changes, stamp("geometry"))
    result = GeometryResult(
        fit=fit,
        rig_text=rig_text,
        written=None,
        plot=None,
        data_rms_before=_rms(fit.residual_before),
        data_rms_after=_rms(fit.residual_after),
        workspace_change=_rms(change),
        workspace_sigma=_propagated_sigma(fit, q, th),
        seen_sigma=_propagated_sigma(fit, q, th, seen=True) if fit.frame else None,
        points=len(m.pose),
        frame=request.frame,
        hints=_hints(fit),
    )
    if problems:  # nothing is written: the report says what the fit came to, and why not
        raise GeometryRefused(f"refused, nothing written: {'; '.join(problems)}", result)
    from campaign.calibration.plot import draw_geometry_residuals, pose_labels

    if request.out is not None:  # the rig file first: it is what the fit is for
        result.written = rig_output.write(result.rig_text)
    labels = pose_labels(m.pose, m.theta_deg)
    draw_geometry_residuals(
        fit.residual_before, fit.residual_after, labels, plot, replace=request.force
    )
    result.plot = plot
    return result


class GeometryRefused(SafetyRefusal):
    """The data cannot measure what was fitted (exit 3): `result` is the fit, unwritten."""

    def __init__(self, message: str, result: GeometryResult) -> None:
        super().__init__(message)
        self.result = result


def _hints(fit: GeometryFit) -> list[str]:
    """What a person should know of this fit's frame."""
    if not fit.frame:
        return []
    f = fit.params[len(PARAM_NAMES) :]
    hints = []
    if not fit.origin_measured:
        hints.append(
            "the movers' common zero (dx's, and the Y movers' mean) is a translation of every "
            "pose, as the instrument's frame offset is: an instrument in a frame of its own "
            "cannot measure it, so it stays the rig file's (the model frame's origin is not "
            "calibrated: give a reference mark, --reference, to measure it)"
        )
    if not len(fit.references) and math.hypot(f[0], f[1]) < 20.0 and abs(f[2]) < 0.05:
        hints.append(
            f"the fitted frame is within {math.hypot(f[0], f[1]):.2f} mm and {abs(f[2]):.3f} "
            "deg of the model frame: if the instrument reads in the model frame, --frame "
            "model also measures the movers' zeros"
        )
    return hints


def geometry_report(result: GeometryResult) -> list[tuple[str, str, str]]:
    fit = result.fit
    ident = fit.identifiability
    names = fit.names
    rows = [("measurements", str(result.points), f"{fit.distinct} distinct poses")]
    rows.append(("frame", result.frame, f"rank {ident.rank} of {len(names)} parameters"))
    for k, name in enumerate(names):
        if k in ident.held:
            rows.append((name, f"{fit.params[k]:.4f}", "HELD: the data cannot tell it apart"))
        else:
            delta = fit.params[k] - fit.prior[k]
            change = f" ({delta:+.4f})" if k < len(PARAM_NAMES) else ""
            rows.append((name, f"{fit.params[k]:.4f}", f"± {fit.standard_error[k]:.4f}{change}"))
    for combo in ident.describe(names):
        rows.append(("not identifiable", combo, ""))
    if len(fit.references):
        seen = reference_rows(fit.params[len(PARAM_NAMES) :], fit.references, 1.0)[0]
        rms = float(np.sqrt(np.mean(seen.reshape(-1, 2) ** 2) * 2))
        rows.append(
            (
                "reference marks",
                str(len(fit.references)),
                f"residual {rms:.4f} mm RMS (sigma {fit.reference_sigma_mm:g})",
            )
        )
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
    if result.seen_sigma is not None:
        rows.append(
            (
                "workspace: as the instrument sees it",
                f"{result.seen_sigma[0]:.4f} mm",
                f"{result.seen_sigma[1]:.5f} deg (RMS, its frame)",
            )
        )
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
    # The matrix's `instrument` step: the external instrument as a program (its command line)
    # or a TCP service (HOST:PORT); neither: the poses are measured by hand (a CSV).
    instrument: list[str] | None = None
    instrument_tcp: str | None = None
    force: bool = False  # replace an existing --out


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
    check_outputs([("run matrix", request.out)], request.force)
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
        write_whole(request.out, text, replace=request.force)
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
        plan = plan_matrix(load_matrix(path), rig, detour_searches=0)  # which, not how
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
        "# the envelope. Visit them with `cts run`; at each, the external instrument reads the",
    ]
    if req.instrument or req.instrument_tcp:
        lines += [
            "# model pose (the `instrument` step, on /cts/instrument in the log); then",
            "#   cts calibrate geometry LOG.mcap --rig ... --out ...",
        ]
    else:
        lines += [
            "# model pose: write one CSV row per point,",
            "#   " + ",".join(COLUMNS),
            "# with the movers as planned (given on each line) and the pose as measured.",
        ]
    lines += [
        "campaign: geometry-calibration",
        f"rig: {rig_ref}",
        "defaults:",
        "  settle_s: 1.0",
        "  tolerance: {position_mm: 5, alpha_deg: 1}  # the rig is not calibrated yet",
    ]
    if req.instrument:
        lines.append(f"  instrument: {{command: {json.dumps(req.instrument)}, timeout_s: 60}}")
    elif req.instrument_tcp:
        lines.append(f"  instrument: {{tcp: {json.dumps(req.instrument_tcp)}, timeout_s: 60}}")
    lines.append("runs:")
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

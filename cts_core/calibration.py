"""The fits of `cts calibrate` (docs/calibration.md): pure maths, numpy only.

Potentiometers: `fit_pot` fits counts = a + b (mm - d backlash / 2) to a sweep
in both directions d = +1, -1, where mm is the step count's position: the
carriage lags the nut by half the backlash in the direction of motion. The
result is the offset a (counts at zero), the gain b (counts per mm), the
backlash (the hysteresis between directions), the residuals (the integral
nonlinearity) and the noise of the samples at rest.

Geometry: `fit_geometry` is a weighted Gauss-Newton least squares of the
pose measured by an external instrument against `pose_model`, the forward
kinematics with the mover zero offsets and the theta offset, with its analytic
Jacobian (`pose_jacobian`). `identifiability` tells which parameters the data
cannot tell apart (SVD of the column-scaled Jacobian); those are held, never
fitted silently. `d_optimal` chooses the poses to measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from .geometry import CtsGeometry
from .kinematics import AXIS_NAMES, forward

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_DEG = math.pi / 180.0
_RAD = 180.0 / math.pi


# --- potentiometers ------------------------------------------------------------------------


@dataclass(frozen=True)
class PotFit:
    """A potentiometer's calibration fitted to a two-direction sweep."""

    counts_at_zero: float
    counts_per_mm: float
    backlash_mm: float  # the hysteresis between directions
    residual_counts: FloatArray  # per position: measured minus fitted, counts
    residual_mm: FloatArray  # the same in mm (divided by the gain)
    noise_counts: float  # pooled sigma of the samples at rest
    points: int

    @property
    def inl_max_mm(self) -> float:
        return float(np.max(np.abs(self.residual_mm))) if self.points else math.nan

    @property
    def inl_rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.residual_mm**2))) if self.points else math.nan


def fit_pot(
    position_mm: FloatArray,
    direction: FloatArray,
    counts_mean: FloatArray,
    counts_std: FloatArray | None = None,
    samples: int = 1,
) -> PotFit:
    """Least squares of counts = a + b (mm - direction * backlash / 2).

    position_mm: the step counts' positions (the nut); direction: +1 where the
    position was approached moving positive, -1 negative; counts_mean: the mean
    of the settled samples there; counts_std: their standard deviation
    (`samples` each) for the noise. Linear in (a, b, c = -b backlash / 2),
    solved exactly; needs both directions and at least two positions each.
    """
    x = np.asarray(position_mm, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    y = np.asarray(counts_mean, dtype=np.float64)
    if not (x.shape == d.shape == y.shape and x.ndim == 1):
        raise ValueError("position_mm, direction and counts_mean must be 1-D of one length")
    if np.count_nonzero(d > 0) < 2 or np.count_nonzero(d < 0) < 2:
        raise ValueError("need at least two positions in each direction")
    design = np.column_stack((np.ones_like(x), x, d))
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    a, b, c = (float(v) for v in coef)
    if b == 0:
        raise ValueError("the counts do not change with the position: no gain to fit")
    residual = y - design @ coef
    noise = math.nan
    if counts_std is not None and samples > 1:
        noise = float(np.sqrt(np.mean(np.asarray(counts_std, dtype=np.float64) ** 2)))
    return PotFit(
        counts_at_zero=a,
        counts_per_mm=b,
        backlash_mm=-2.0 * c / b,
        residual_counts=residual,
        residual_mm=residual / b,
        noise_counts=noise,
        points=len(x),
    )


# --- geometry ------------------------------------------------------------------------------

PARAM_NAMES = (
    "support_length_mm",
    "p02_offset_x_mm",
    "p02_offset_y_mm",
    "sting_sx_mm",
    "sting_sy_mm",
    "sting_tip_mm",
    *(f"{name}_zero_mm" for name in AXIS_NAMES),
    "theta_offset_deg",
)
"""The geometry fit's parameters, in the order of every parameter vector here."""
GEOMETRY_PARAMS = PARAM_NAMES[:6] + PARAM_NAMES[9:]  # the CtsGeometry fields among them
ZERO_PARAMS = PARAM_NAMES[6:9]  # the movers' zero offsets (the pots' counts_at_zero)


def params_of(geometry: CtsGeometry, zero_mm: tuple[float, float, float] = (0, 0, 0)) -> FloatArray:
    """The parameter vector of a geometry and mover zero offsets."""
    g = geometry
    return np.array(
        [
            g.support_length_mm,
            g.p02_offset_x_mm,
            g.p02_offset_y_mm,
            g.sting_sx_mm,
            g.sting_sy_mm,
            g.sting_tip_mm,
            *zero_mm,
            g.theta_offset_deg,
        ],
        dtype=np.float64,
    )


def geometry_of(params: FloatArray) -> CtsGeometry:
    """The CtsGeometry of a parameter vector (its zero offsets left out)."""
    p = [float(v) for v in params]
    return CtsGeometry(
        support_length_mm=p[0],
        p02_offset_x_mm=p[1],
        p02_offset_y_mm=p[2],
        sting_sx_mm=p[3],
        sting_sy_mm=p[4],
        sting_tip_mm=p[5],
        theta_offset_deg=p[9],
    )


def pose_model(params: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray) -> FloatArray:
    """(x_mm, y_mm, alpha_deg) rows for mover rows (N, 3) and nominal thetas (N,): the
    forward kinematics of `params`' geometry at movers + zero offsets."""
    q = np.asarray(movers_mm, dtype=np.float64).reshape(-1, 3) + np.asarray(params[6:9])
    g = replace(geometry_of(params), theta_offset_deg=0.0)
    th = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (len(q),)) + params[9]
    pose = forward(q[:, 0], q[:, 1], q[:, 2], th, g)
    return np.column_stack((pose.x_mm, pose.y_mm, pose.alpha_deg))


def pose_jacobian(params: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray) -> FloatArray:
    """d(x_mm, y_mm, alpha_deg) / d(params), shape (N, 3, 10), analytic.

    In the model frame (origin P_M at rest) the forward kinematics is
        x = dx + z_x + (L/2 - S_X)(c - 1) + S_Y s - S_T (cos a - 1)
        y = (dyf + dym + z_f + z_m)/2 - S_Y (c - 1) - S_X s + S_T sin a
        a = theta + theta_offset - beta,  s = sin beta = (dym + z_m - dyf - z_f) / L
    so the P0.2 offsets do not appear: their columns are zero (the model frame
    moves with them), and `identifiability` says so.
    """
    p = np.asarray(params, dtype=np.float64)
    length, _, _, sx, sy, st = (float(v) for v in p[:6])
    q = np.asarray(movers_mm, dtype=np.float64).reshape(-1, 3) + p[6:9]
    th = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (len(q),)) + p[9]
    s = (q[:, 2] - q[:, 1]) / length
    c = np.sqrt(1.0 - s * s)
    a = th * _DEG - np.arcsin(s)
    sa, ca = np.sin(a), np.cos(a)
    h = length / 2.0
    dx_ds = -(h - sx) * s / c + sy - st * sa / c
    dy_ds = sy * s / c - sx - st * ca / c
    da_ds = -_RAD / c
    ds_dl = -s / length
    jac = np.zeros((len(q), 3, len(PARAM_NAMES)))
    # support_length_mm: explicitly through h in x, and through s everywhere.
    jac[:, 0, 0] = (c - 1.0) / 2.0 + dx_ds * ds_dl
    jac[:, 1, 0] = dy_ds * ds_dl
    jac[:, 2, 0] = da_ds * ds_dl
    # sting_sx_mm, sting_sy_mm, sting_tip_mm
    jac[:, 0, 3], jac[:, 1, 3] = -(c - 1.0), -s
    jac[:, 0, 4], jac[:, 1, 4] = s, -(c - 1.0)
    jac[:, 0, 5], jac[:, 1, 5] = -(ca - 1.0), sa
    # zero offsets: dx adds to x; dyf and dym to y (half each) and to s.
    jac[:, 0, 6] = 1.0
    for col, sign in ((7, -1.0), (8, 1.0)):
        jac[:, 0, col] = dx_ds * sign / length
        jac[:, 1, col] = 0.5 + dy_ds * sign / length
        jac[:, 2, col] = da_ds * sign / length
    # theta_offset_deg: through alpha only.
    jac[:, 0, 9] = st * sa * _DEG
    jac[:, 1, 9] = st * ca * _DEG
    jac[:, 2, 9] = 1.0
    return jac


@dataclass(frozen=True)
class Identifiability:
    """What the data can tell apart, from the SVD of the column-scaled Jacobian."""

    rank: int
    singular_values: FloatArray  # of the column-scaled, weighted Jacobian, largest first
    free: tuple[int, ...]  # the parameters that can be fitted
    held: tuple[int, ...]  # those that cannot: held at their prior value
    # Each near-dependent combination: [(parameter index, weight), ...], largest first.
    combinations: tuple[tuple[tuple[int, float], ...], ...]

    def describe(self, names: tuple[str, ...] = PARAM_NAMES) -> list[str]:
        lines = []
        for combo in self.combinations:
            terms = " ".join(f"{w:+.3f}*{names[i]}" for i, w in combo if abs(w) >= 0.05)
            lines.append(terms)
        return lines


def identifiability(
    jac: FloatArray, candidates: tuple[int, ...] | None = None, rcond: float = 1e-6
) -> Identifiability:
    """Rank and near-dependent combinations of a weighted Jacobian (M, P).

    Columns are scaled to unit norm first, so that millimetres and degrees
    compare; a singular value below rcond times the largest is a combination the
    data cannot see. For each such combination the parameter weighing most in
    it is held (zero columns first), until the rest has full rank.
    """
    j = np.asarray(jac, dtype=np.float64)
    cols = tuple(range(j.shape[1])) if candidates is None else tuple(candidates)
    norms = np.linalg.norm(j[:, cols], axis=0)
    held = [c for c, n in zip(cols, norms, strict=True) if n == 0.0]
    free = [c for c in cols if c not in held]
    combinations: list[tuple[tuple[int, float], ...]] = [((c, 1.0),) for c in held]
    while free:
        scaled = j[:, free] / np.linalg.norm(j[:, free], axis=0)
        _, sv, vt = np.linalg.svd(scaled, full_matrices=False)
        if sv[-1] >= rcond * sv[0]:
            break
        vector = vt[-1]
        order = np.argsort(-np.abs(vector))
        combinations.append(tuple((free[k], float(vector[k])) for k in order))
        held.append(free[int(order[0])])
        free.remove(free[int(order[0])])
    scaled_all = j[:, free] / np.linalg.norm(j[:, free], axis=0) if free else j[:, :0]
    sv_all: FloatArray = (
        np.linalg.svd(scaled_all, compute_uv=False) if free else np.zeros(0)
    ).astype(np.float64)
    return Identifiability(
        rank=len(free),
        singular_values=sv_all,
        free=tuple(free),
        held=tuple(sorted(held)),
        combinations=tuple(combinations),
    )


@dataclass(frozen=True)
class GeometryFit:
    params: FloatArray  # fitted (held ones at their prior)
    prior: FloatArray
    standard_error: FloatArray  # nan for held parameters
    identifiability: Identifiability
    residual_before: FloatArray  # (N, 3) measured minus model, at the prior
    residual_after: FloatArray
    iterations: int


def _weights(sigma: tuple[float, float, float]) -> FloatArray:
    return 1.0 / np.asarray(sigma, dtype=np.float64)


def fit_geometry(
    prior: FloatArray,
    movers_mm: FloatArray,
    theta_deg: FloatArray,
    measured: FloatArray,
    sigma: tuple[float, float, float] = (0.02, 0.02, 0.005),
    iterations: int = 20,
) -> GeometryFit:
    """Weighted Gauss-Newton least squares of the parameters on measured poses.

    measured: (N, 3) rows of (x_mm, y_mm, alpha_deg) from the external instrument;
    sigma: the instrument's noise on each, the weights. Parameters the data
    cannot tell apart (`identifiability`) are held at the prior. The standard
    errors are those of the weighted fit scaled by its reduced chi-square.
    """
    p0 = np.asarray(prior, dtype=np.float64).copy()
    q = np.asarray(movers_mm, dtype=np.float64).reshape(-1, 3)
    th = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (len(q),))
    meas = np.asarray(measured, dtype=np.float64).reshape(-1, 3)
    w = _weights(sigma)
    before = meas - pose_model(p0, q, th)
    jw = (pose_jacobian(p0, q, th) * w[None, :, None]).reshape(-1, len(p0))
    ident = identifiability(jw)
    free = list(ident.free)
    p = p0.copy()
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 (the count is reported)
        r = ((meas - pose_model(p, q, th)) * w).ravel()
        jw = (pose_jacobian(p, q, th) * w[None, :, None]).reshape(-1, len(p))[:, free]
        step, *_ = np.linalg.lstsq(jw, r, rcond=None)
        p[free] += step
        if np.all(np.abs(step) < 1e-10 * (1.0 + np.abs(p[free]))):
            break
    after = meas - pose_model(p, q, th)
    jw = (pose_jacobian(p, q, th) * w[None, :, None]).reshape(-1, len(p))[:, free]
    dof = jw.shape[0] - len(free)
    chi2 = float(np.sum((after * w) ** 2))
    scale = chi2 / dof if dof > 0 else 1.0
    cov = np.linalg.inv(jw.T @ jw) * scale
    se = np.full(len(p), math.nan)
    se[free] = np.sqrt(np.diag(cov))
    return GeometryFit(p, p0, se, ident, before, after, done)


def workspace_error(
    params_a: FloatArray, params_b: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray
) -> tuple[float, float]:
    """RMS position error (mm, in the plane) and RMS alpha error (deg) between two
    parameter sets over mover rows, each in its own model frame."""
    a = pose_model(params_a, movers_mm, theta_deg)
    b = pose_model(params_b, movers_mm, theta_deg)
    d = a - b
    position = float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
    return position, float(np.sqrt(np.mean(d[:, 2] ** 2)))


def optimal_design(
    params: FloatArray,
    movers_mm: FloatArray,
    theta_deg: FloatArray,
    count: int,
    criterion: str = "D",
    sigma: tuple[float, float, float] = (0.02, 0.02, 0.005),
    sweeps: int = 4,
) -> IntArray:
    """`count` rows of the candidates, chosen by an optimal-design criterion.

    "D" (D-optimal) maximises det(J^T W J) over the identifiable parameters:
    the smallest joint confidence region of the parameters. "I" (I-optimal)
    minimises the mean variance of the predicted position over the candidates
    themselves, taken as the workspace: trace(A (J^T W J)^-1) with A the mean of
    J_xy^T J_xy, the criterion of the pose error after calibration. Both start
    from a greedy D-optimal selection and exchange poses (Fedorov) while the
    criterion improves.
    """
    if criterion not in ("D", "I"):
        raise ValueError(f"criterion {criterion!r}: 'D' or 'I'")
    q = np.asarray(movers_mm, dtype=np.float64).reshape(-1, 3)
    th = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (len(q),))
    if count > len(q):
        raise ValueError(f"{count} poses asked for among only {len(q)} candidates")
    w = _weights(sigma)
    jac = pose_jacobian(params, q, th)
    jw = jac * w[None, :, None]
    free = list(identifiability(jw.reshape(-1, len(params))).free)
    if count * 3 < len(free):
        raise ValueError(f"{count} poses cannot identify {len(free)} parameters")
    blocks = jw[:, :, free]  # (N, 3, F)
    scale = np.linalg.norm(blocks.reshape(-1, len(free)), axis=0)
    blocks = blocks / scale  # column scaling changes neither criterion's choice
    info_each = np.einsum("nki,nkj->nij", blocks, blocks)
    xy = jac[:, :2, :][:, :, free] / scale
    a_mean = np.einsum("nki,nkj->ij", xy, xy) / len(q)
    ridge = 1e-9 * np.eye(len(free))

    def score(infos: FloatArray) -> FloatArray:  # (..., F, F) -> higher is better
        if criterion == "D":
            sign, value = np.linalg.slogdet(infos + ridge)
            return np.where(sign > 0, value, -np.inf)
        inv = np.linalg.inv(infos + ridge)
        trace: FloatArray = -np.einsum("ij,...ji->...", a_mean, inv)
        return trace

    chosen: list[int] = []
    total = ridge.copy()
    for _ in range(count):  # greedy D-optimal start: det(M + B^T B) / det(M)
        inv = np.linalg.inv(total)
        gain = np.linalg.slogdet(
            np.eye(3)[None] + np.einsum("nki,ij,nlj->nkl", blocks, inv, blocks)
        )[1]
        gain[chosen] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        total = total + info_each[best]
    current = float(score(total))
    for _ in range(sweeps):
        improved = False
        for slot in range(count):
            trials = total - info_each[chosen[slot]] + info_each  # every candidate in the slot
            values = score(trials)
            values[chosen] = -np.inf
            best = int(np.argmax(values))
            if values[best] > current + 1e-12 * abs(current):
                total, current, improved = trials[best], float(values[best]), True
                chosen[slot] = best
        if not improved:
            break
    return np.array(chosen, dtype=np.int64)

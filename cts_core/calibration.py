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
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from .geometry import CtsGeometry
from .kinematics import forward
from .pot import Linearity
from .record import FRAME_NAMES as FRAME_NAMES  # the parameters' names, kept numpy-free
from .record import PARAM_NAMES as PARAM_NAMES
from .record import TILT_NAMES as TILT_NAMES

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


def fit_linearity(
    position_mm: FloatArray, counts_mean: FloatArray, fit: PotFit, samples: int = 1
) -> Linearity:
    """The INL correction table of a swept potentiometer (docs/calibration.md).

    Its knots are the positions swept: at each, the raw counts and the residual of the
    straight line `fit` (the INL), both directions' averaged (the same positions, so the
    backlash is out of it). `residual_counts` estimates what the table leaves between its
    knots: their error sigma_k (from the two directions' difference at each position, at
    least the samples' noise / sqrt(samples a knot)), and the spline's own error,
    from the knots' fourth differences D4 (a cubic spline's error is about 5/384 of the
    fourth derivative times h^4, which is D4, once D4's noise, 70 sigma_k^2, is taken out).
    `uncorrected_counts` is the INL's peak over the sweep: what a reading outside the table
    may be off by.
    Raises ValueError when the knots are not monotonic (a sweep that cannot be a table).
    """
    x = np.asarray(position_mm, dtype=np.float64)
    y = np.asarray(counts_mean, dtype=np.float64)
    if not (x.shape == y.shape == fit.residual_counts.shape):
        raise ValueError("position_mm, counts_mean and the fit's residuals must be of one length")
    _, where = np.unique(np.round(x, 6), return_inverse=True)
    per_knot = np.bincount(where).astype(np.float64)
    knot_counts = np.bincount(where, weights=y) / per_knot
    knot_inl = np.bincount(where, weights=fit.residual_counts) / per_knot
    order = np.argsort(knot_counts)
    c, v, m = knot_counts[order], knot_inl[order], per_knot[order]
    noise = fit.noise_counts if math.isfinite(fit.noise_counts) else 0.0
    sigma_k2 = float(np.mean(noise**2 / (max(samples, 1) * m)))
    # Where both directions measured a position, their residuals' difference holds every
    # error of a knot (the noise, and a carriage that does not end two moves alike): the
    # mean of two is off by a quarter of its variance.
    pairs = [fit.residual_counts[where == k] for k in range(len(per_knot)) if per_knot[k] == 2]
    if pairs:
        sigma_k2 = max(sigma_k2, float(np.mean([(a - b) ** 2 for a, b in pairs])) / 4.0)
    interp2 = 0.0
    if len(c) >= 5:
        d4 = np.diff(v, 4)  # the knots about evenly spaced: the sweep's positions
        interp2 = max(0.0, float(np.mean(d4**2)) - 70.0 * sigma_k2) * (5.0 / 384.0) ** 2
    return Linearity(
        counts=tuple(float(k) for k in c),
        inl_counts=tuple(float(k) for k in v),
        residual_counts=math.sqrt(interp2 + sigma_k2),
        uncorrected_counts=float(np.max(np.abs(fit.residual_counts))) if fit.points else 0.0,
    )


# --- geometry ------------------------------------------------------------------------------

GEOMETRY_PARAMS = PARAM_NAMES[:6] + PARAM_NAMES[9:]  # the CtsGeometry fields among them
ZERO_PARAMS = PARAM_NAMES[6:9]  # the movers' zero offsets (the pots' counts_at_zero)
ALL_NAMES = PARAM_NAMES + FRAME_NAMES
# Which parameter of a combination the data cannot see is held, first in this order: the
# P0.2 offsets (never in the pose), then the movers' zeros, which an instrument's frame offset
# moves as a whole (the dx zero and the Y zeros' mean are a translation of everything):
# the frame's offset is what an instrument in its own frame measures, the zeros are not.
HOLD_FIRST = (1, 2, 6, 7, 8)
TILT_PARAMS = PARAM_NAMES[:7] + TILT_NAMES + PARAM_NAMES[9:]
"""The fit's parameters in an instrument's own frame without a reference: the Y zeros as
their mean (index 7, held with dx's: the movers' common zero, a translation the frame's
offset cannot be told from) and their difference (fitted: the support's tilt at zero, with
the common zero moved so that the model frame's origin stays: `fit_basis`)."""


def directions(names: tuple[str, ...]) -> FloatArray:
    """(10, len(names)): how each named parameter (FIT_NAMES) moves the rig's parameter
    vector (PARAM_NAMES): itself; the Y zeros' mean both Y zeros; their difference dyf's
    by -1/2 and dym's by +1/2."""
    out = np.zeros((len(PARAM_NAMES), len(names)))
    for k, name in enumerate(names):
        if name in TILT_NAMES:
            out[7:9, k] = (1.0, 1.0) if name == TILT_NAMES[0] else (-0.5, 0.5)
        else:
            out[PARAM_NAMES.index(name), k] = 1.0
    return out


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


def to_frame(frame: FloatArray, pose: FloatArray) -> FloatArray:
    """Model-frame pose rows (N, 3) in the instrument's frame (x_mm, y_mm, rotation_deg)."""
    f = np.asarray(frame, dtype=np.float64)
    c, s = math.cos(f[2] * _DEG), math.sin(f[2] * _DEG)
    x, y = pose[:, 0], pose[:, 1]
    return np.column_stack((c * x - s * y + f[0], s * x + c * y + f[1], pose[:, 2] + f[2]))


def from_frame(frame: FloatArray, pose: FloatArray) -> FloatArray:
    """Instrument-frame pose rows (N, 3) in the model frame: the inverse of `to_frame`."""
    f = np.asarray(frame, dtype=np.float64)
    c, s = math.cos(f[2] * _DEG), math.sin(f[2] * _DEG)
    x, y = pose[:, 0] - f[0], pose[:, 1] - f[1]
    return np.column_stack((c * x + s * y, -s * x + c * y, pose[:, 2] - f[2]))


def frame_zeroed_at(pose: FloatArray) -> FloatArray:
    """The frame of an instrument zeroed on a pose (x_mm, y_mm, alpha_deg of the model
    frame): that pose reads (0, 0, 0) in it, its X axis along the model's there."""
    x, y, alpha = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
    c, s = math.cos(-alpha * _DEG), math.sin(-alpha * _DEG)
    return np.array([-(c * x - s * y), -(s * x + c * y), -alpha])


def measured_model(params: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray) -> FloatArray:
    """What the instrument reads: `pose_model`, in its frame when `params` has the frame's
    three parameters after the rig's ten."""
    pose = pose_model(params[: len(PARAM_NAMES)], movers_mm, theta_deg)
    return to_frame(params[len(PARAM_NAMES) :], pose) if len(params) > len(PARAM_NAMES) else pose


def measured_jacobian(
    params: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray
) -> FloatArray:
    """d(measured_model) / d(params), (N, 3, 10) or (N, 3, 13) with the frame."""
    n_rig = len(PARAM_NAMES)
    jac = pose_jacobian(params[:n_rig], movers_mm, theta_deg)
    if len(params) == n_rig:
        return jac
    rot = float(params[n_rig + 2]) * _DEG
    c, s = math.cos(rot), math.sin(rot)
    pose = pose_model(params[:n_rig], movers_mm, theta_deg)
    out = np.zeros((len(pose), 3, n_rig + 3))
    out[:, 0, :n_rig] = c * jac[:, 0] - s * jac[:, 1]
    out[:, 1, :n_rig] = s * jac[:, 0] + c * jac[:, 1]
    out[:, 2, :n_rig] = jac[:, 2]
    out[:, 0, n_rig] = 1.0
    out[:, 1, n_rig + 1] = 1.0
    out[:, 0, n_rig + 2] = (-s * pose[:, 0] - c * pose[:, 1]) * _DEG
    out[:, 1, n_rig + 2] = (c * pose[:, 0] - s * pose[:, 1]) * _DEG
    out[:, 2, n_rig + 2] = 1.0
    return out


def initial_frame(model: FloatArray, measured: FloatArray) -> FloatArray:
    """The rigid transform (x_mm, y_mm, rotation_deg) taking model-frame positions to the
    measured ones, least squares (2-D Procrustes): Gauss-Newton's start, whatever the
    instrument's rotation. The angles' mean difference breaks the tie of one position."""
    a, b = model[:, :2], measured[:, :2]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if len(a) >= 2 and np.ptp(a, axis=0).max() > 0:
        h = (a - ca).T @ (b - cb)
        rot = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    else:
        rot = float(np.mean(measured[:, 2] - model[:, 2])) * _DEG
    c, s = math.cos(rot), math.sin(rot)
    offset = cb - np.array([[c, -s], [s, c]]) @ ca
    return np.array([offset[0], offset[1], rot * _RAD])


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
    jac: FloatArray,
    candidates: tuple[int, ...] | None = None,
    rcond: float = 1e-6,
    hold_first: tuple[int, ...] = HOLD_FIRST,
) -> Identifiability:
    """Rank and near-dependent combinations of a weighted Jacobian (M, P).

    Columns are scaled to unit norm first, so that millimetres and degrees compare; a
    singular value below rcond times the largest is a combination the data cannot see,
    and so is every direction beyond the M rows (M < P: fewer equations than parameters).
    For each such combination one parameter is held (zero columns first): the heaviest of
    `hold_first` that weighs in it (a tenth of the largest weight or more), else the one
    weighing most; until the rest has full rank.
    """
    j = np.asarray(jac, dtype=np.float64)
    cols = tuple(range(j.shape[1])) if candidates is None else tuple(candidates)
    norms = np.linalg.norm(j[:, cols], axis=0)
    held = [c for c, n in zip(cols, norms, strict=True) if n == 0.0]
    free = [c for c in cols if c not in held]
    combinations: list[tuple[tuple[int, float], ...]] = [((c, 1.0),) for c in held]
    while free:
        scaled = j[:, free] / np.linalg.norm(j[:, free], axis=0)
        # The full V only when there are fewer rows than parameters (U is then small).
        _, sv, vt = np.linalg.svd(scaled, full_matrices=scaled.shape[0] < len(free))
        # Beyond the rows there are no singular values: those directions are unseen.
        if len(sv) >= len(free) and sv[-1] >= rcond * sv[0]:
            break
        vector = vt[-1]
        order = np.argsort(-np.abs(vector))
        combinations.append(tuple((free[k], float(vector[k])) for k in order))
        # `order` is by weight, largest first: the first of those that weigh in and are to be
        # held first, else the heaviest.
        weighs = [free[k] for k in order if abs(vector[k]) >= 0.1 * abs(vector[order[0]])]
        pick = next((p for p in weighs if p in hold_first), free[int(order[0])])
        held.append(pick)
        free.remove(pick)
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
    params: FloatArray  # fitted (held ones at their prior); the frame's three after, if fitted
    prior: FloatArray
    standard_error: FloatArray  # nan for held parameters
    identifiability: Identifiability
    residual_before: FloatArray  # (N, 3) measured minus model, at the prior (the frame fitted)
    residual_after: FloatArray
    iterations: int
    covariance: FloatArray  # of the free parameters, in identifiability.free's order
    distinct: int  # distinct poses measured (duplicates counted once)
    rig_names: tuple[str, ...] = PARAM_NAMES  # or TILT_PARAMS: what params[:10] are
    basis: FloatArray | None = None  # fit_basis: params to PARAM_NAMES' (None: the same)
    # The reference marks that tie the frame's offset, rows (x_i, y_i, x_m, y_m) mm: where
    # the instrument read each and where it is in the model frame; and their sigma.
    references: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    reference_sigma_mm: float = 0.02

    @property
    def frame(self) -> bool:
        """Whether the instrument's frame was fitted (its parameters follow the rig's)."""
        return len(self.params) > len(PARAM_NAMES)

    @property
    def names(self) -> tuple[str, ...]:
        return self.rig_names + FRAME_NAMES[: len(self.params) - len(PARAM_NAMES)]

    @property
    def to_rig(self) -> FloatArray:
        """The square matrix taking `params` to the rig's parameter vector (PARAM_NAMES),
        the frame's after it unchanged (`fit_basis`)."""
        return np.eye(len(self.params)) if self.basis is None else self.basis

    @property
    def physical(self) -> FloatArray:
        """`params` as PARAM_NAMES (and the frame's): what `measured_model` takes."""
        return np.asarray(self.to_rig @ self.params, dtype=np.float64)

    @property
    def rig_params(self) -> FloatArray:
        return self.physical[: len(PARAM_NAMES)]

    @property
    def origin_measured(self) -> bool:
        """Whether the movers' common zero was fitted (not held: the model frame's origin)."""
        held = {self.names[k] for k in self.identifiability.held}
        return not held & {"dx_zero_mm", "dyf_zero_mm", "y_zero_mm"}

    def jacobian(self, movers_mm: FloatArray, theta_deg: FloatArray) -> FloatArray:
        """d(measured_model) / d(params), in the fit's parameters."""
        return measured_jacobian(self.physical, movers_mm, theta_deg) @ self.to_rig

    @property
    def dof(self) -> int:
        """Degrees of freedom left: 3 equations a distinct pose and 2 a reference mark, less
        the parameters fitted."""
        return 3 * self.distinct + 2 * len(self.references) - len(self.identifiability.free)


def fit_basis(rig_names: tuple[str, ...], size: int, prior: FloatArray) -> FloatArray:
    """The square matrix taking the fit's parameters (`rig_names`, then the frame's) to the
    rig's (PARAM_NAMES, then the frame's). With TILT_PARAMS every fitted rig parameter also
    moves the movers' common zero (dx's, the Y zeros' mean: held, a translation) by what keeps
    the pose at the movers' zero (theta 0), the model frame's origin, where `prior` has it
    (to first order): a tilt zero or a theta offset moves every pose by nearly one
    translation (the sting's lever), which an instrument in its own frame cannot see either.
    So the origin stays the rig file's, and the pose's stated uncertainty is the shape's
    about it."""
    n = len(PARAM_NAMES)
    out = np.eye(size)
    out[:n, :n] = directions(rig_names)
    if rig_names == TILT_PARAMS:
        # At the movers' zero dx's zero moves x alone and the Y zeros' mean y alone, by 1.
        moves = pose_jacobian(prior[:n], np.zeros((1, 3)), np.zeros(1))[0] @ out[:n, :n]
        for k in set(range(n)) - {6, 7}:
            out[:n, k] -= moves[0, k] * out[:n, 6] + moves[1, k] * out[:n, 7]
    return out


def _hold_first(rig_names: tuple[str, ...], frame: bool) -> tuple[int, ...]:
    """Which parameters `identifiability` holds first: the P0.2 offsets; in an instrument's
    frame the movers' zeros before its offset (with the zeros' mean and difference, the
    common zero: dx's and the mean)."""
    if rig_names == TILT_PARAMS:
        return (1, 2, 6, 7)
    return HOLD_FIRST if frame else HOLD_FIRST[:2]


def _with_references(
    jw: FloatArray, params: FloatArray, references: FloatArray, sigma_mm: float
) -> FloatArray:
    """A weighted Jacobian (M, P) with the reference marks' rows below it (on the frame's
    parameters, the last three of `params`)."""
    if not len(references):
        return jw
    rows = np.zeros((2 * len(references), jw.shape[1]))
    rows[:, -3:] = reference_rows(params[-3:], references, sigma_mm)[1]
    return np.vstack((jw, rows))


def reference_rows(
    frame: FloatArray, references: FloatArray, sigma_mm: float
) -> tuple[FloatArray, FloatArray]:
    """The reference marks' weighted residuals (2K,), instrument reading less the model-frame
    mark in the instrument's frame, and their Jacobian (2K, 3) on the frame's parameters."""
    refs = np.asarray(references, dtype=np.float64).reshape(-1, 4)
    marks = np.column_stack((refs[:, 2:4], np.zeros(len(refs))))
    seen = to_frame(frame, marks)
    residual = (refs[:, :2] - seen[:, :2]).ravel() / sigma_mm
    rot = float(frame[2]) * _DEG
    c, s = math.cos(rot), math.sin(rot)
    jac = np.zeros((len(refs), 2, 3))
    jac[:, 0, 0] = jac[:, 1, 1] = 1.0
    jac[:, 0, 2] = (-s * marks[:, 0] - c * marks[:, 1]) * _DEG
    jac[:, 1, 2] = (c * marks[:, 0] - s * marks[:, 1]) * _DEG
    return residual, jac.reshape(-1, 3) / sigma_mm


def _weights(sigma: tuple[float, float, float]) -> FloatArray:
    return 1.0 / np.asarray(sigma, dtype=np.float64)


def distinct_poses(movers_mm: FloatArray, theta_deg: FloatArray) -> int:
    """How many different (movers, theta) rows there are (to a micrometre)."""
    rows = np.column_stack((np.asarray(movers_mm).reshape(-1, 3), np.asarray(theta_deg)))
    return len(np.unique(np.round(rows, 3), axis=0))


def fit_geometry(
    prior: FloatArray,
    movers_mm: FloatArray,
    theta_deg: FloatArray,
    measured: FloatArray,
    sigma: tuple[float, float, float] = (0.02, 0.02, 0.005),
    iterations: int = 20,
    frame: bool = False,
    references: FloatArray | None = None,
    reference_sigma_mm: float = 0.02,
) -> GeometryFit:
    """Weighted Gauss-Newton least squares of the parameters on measured poses.

    measured: (N, 3) rows of (x_mm, y_mm, alpha_deg) from the external instrument;
    sigma: the instrument's noise on each, the weights. With `frame` the instrument reads
    in a frame of its own: its rigid transform (FRAME_NAMES) is fitted with the rig, from
    a Procrustes start. Then without `references` the movers' common zero (dx's, the Y
    zeros' mean) is a translation of every pose that the frame's offset cannot be told
    from: the Y zeros are fitted as their mean and difference (TILT_PARAMS) and the mean
    held with dx's, so that the model frame's origin stays the prior's. `references`, rows
    (x_i, y_i, x_m, y_m) of marks read by the instrument at a known model-frame position
    (`reference_sigma_mm` each coordinate), tie the frame's offset: then the zeros are fitted
    as they are. Parameters the data cannot tell apart (`identifiability`) are held at the
    prior. The standard errors are those of the weighted fit scaled by its reduced
    chi-square, on the distinct poses' (and the marks') degrees of freedom.
    """
    q = np.asarray(movers_mm, dtype=np.float64).reshape(-1, 3)
    th = np.broadcast_to(np.asarray(theta_deg, dtype=np.float64), (len(q),))
    meas = np.asarray(measured, dtype=np.float64).reshape(-1, 3)
    refs = np.zeros((0, 4)) if references is None else np.asarray(references, np.float64)
    refs = refs.reshape(-1, 4)
    if len(refs) and not frame:
        raise ValueError("reference marks tie an instrument's own frame: fit it (frame=True)")
    names = TILT_PARAMS if frame and not len(refs) else PARAM_NAMES
    p0 = np.asarray(prior, dtype=np.float64).copy()[: len(PARAM_NAMES)]
    if frame:
        p0 = np.concatenate((p0, initial_frame(pose_model(p0, q, th), meas)))
    basis = fit_basis(names, len(p0), p0)
    u0: FloatArray = np.linalg.solve(basis, p0).astype(np.float64)  # the prior, fit basis
    w = _weights(sigma)

    def residual(u: FloatArray) -> FloatArray:
        r = ((meas - measured_model(basis @ u, q, th)) * w).ravel()
        if not len(refs):
            return r
        return np.concatenate((r, reference_rows(u[-3:], refs, reference_sigma_mm)[0]))

    def jacobian(u: FloatArray) -> FloatArray:
        jw = (measured_jacobian(basis @ u, q, th) * w[None, :, None]).reshape(-1, len(u))
        return _with_references(jw @ basis, u, refs, reference_sigma_mm)

    before = meas - measured_model(p0, q, th)
    ident = identifiability(jacobian(u0), hold_first=_hold_first(names, frame))
    free = list(ident.free)
    u = u0.copy()
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 (the count is reported)
        step, *_ = np.linalg.lstsq(jacobian(u)[:, free], residual(u), rcond=None)
        u[free] += step
        if np.all(np.abs(step) < 1e-10 * (1.0 + np.abs(u[free]))):
            break
    after = meas - measured_model(basis @ u, q, th)
    jw = jacobian(u)[:, free]
    distinct = distinct_poses(q, th)
    dof = 3 * distinct + 2 * len(refs) - len(free)
    chi2 = float(np.sum(residual(u) ** 2))
    scale = chi2 / dof if dof > 0 else math.nan
    try:
        cov = np.asarray(np.linalg.inv(jw.T @ jw) * scale, dtype=np.float64)
    except np.linalg.LinAlgError:
        cov = np.full((len(free), len(free)), math.nan)
    se = np.full(len(u), math.nan)
    se[free] = np.sqrt(np.abs(np.diag(cov)))
    return GeometryFit(
        u,
        u0,
        se,
        ident,
        before,
        after,
        done,
        cov,
        distinct,
        names,
        basis,
        refs,
        reference_sigma_mm,
    )


ZERO_SE = 1e-9  # mm or deg: a standard error below this is zero but for rounding
MIN_DOF = 3
"""Equations beyond the parameters fitted that a fit must have: the standard errors are
scaled by the residuals' chi-square on these degrees of freedom, which with fewer says
next to nothing about the noise."""
PLAUSIBLE_SE = {"mm": 0.5, "deg": 0.05}
"""The largest standard error a fitted parameter may have: the design values are known to
a few millimetres and the sting tip to a tenth of a degree, so a fit that knows one less
well than this has not measured it."""


def workspace_identifiability(
    fit: GeometryFit,
    movers_mm: FloatArray,
    theta_deg: FloatArray,
    sigma: tuple[float, float, float] = (0.02, 0.02, 0.005),
) -> Identifiability:
    """What poses over the whole workspace (movers_mm, theta_deg) could tell apart, at the
    fitted parameters and in the fit's frame: the combinations no poses can see (the P0.2
    offsets; in an instrument's own frame the movers' absolute zero) are the rig's, the
    others only the data's."""
    w = _weights(sigma)
    jw = (fit.jacobian(movers_mm, theta_deg) * w[None, :, None]).reshape(-1, len(fit.params))
    jw = _with_references(jw, fit.params, fit.references, fit.reference_sigma_mm)
    return identifiability(jw, hold_first=_hold_first(fit.rig_names, fit.frame))


def fit_problems(fit: GeometryFit, workspace: Identifiability | None = None) -> list[str]:
    """Why a fit must not be written (docs/calibration.md, "Refusals"); [] when it may.
    With `workspace` (`workspace_identifiability`), a parameter the data leave held that
    poses over the workspace would measure is one: held at the rig file's value, it would
    bias every parameter it is combined with, and the file would be wrong."""
    names = fit.names
    n_free = len(fit.identifiability.free)
    problems = []
    if fit.dof < MIN_DOF:
        # Enough for every parameter poses over the workspace measure, not only those
        # these few could: with more poses, more are fitted.
        fitted = n_free if workspace is None else max(n_free, workspace.rank)
        needed = (fitted + MIN_DOF + 2) // 3
        problems.append(
            f"{fit.distinct} distinct pose(s) give {3 * fit.distinct} equations for the "
            f"{n_free} parameters fitted: measure at least {needed} distinct poses "
            "(repeating one pose adds none)"
        )
        return problems
    if workspace is not None and fit.identifiability.rank < workspace.rank:
        unseen = [names[k] for k in fit.identifiability.held if k not in workspace.held]
        problems.append(
            f"the {fit.distinct} distinct poses cannot tell {', '.join(unseen) or 'some'} "
            f"apart from the rest (rank {fit.identifiability.rank}; poses over the workspace "
            f"give {workspace.rank}): held at the rig file's values they would bias the "
            "parameters fitted; plan the poses with cts calibrate plan-geometry"
        )
        return problems
    for k in fit.identifiability.free:
        se = float(fit.standard_error[k])
        unit = "deg" if names[k].endswith("_deg") else "mm"
        if not math.isfinite(se):
            problems.append(f"{names[k]}: its standard error is not finite")
        elif se < ZERO_SE:
            problems.append(
                f"{names[k]}: its standard error is zero (the measurements fit exactly: "
                "no instrument does; are they computed, not measured?)"
            )
        elif se > PLAUSIBLE_SE[unit]:
            problems.append(
                f"{names[k]}: standard error {se:.3g} {unit}, above the "
                f"{PLAUSIBLE_SE[unit]:g} {unit} it must be known to: the poses do not measure it"
            )
    return problems


def workspace_error(
    params_a: FloatArray, params_b: FloatArray, movers_mm: FloatArray, theta_deg: FloatArray
) -> tuple[float, float]:
    """RMS position error (mm, in the plane) and RMS alpha error (deg) between two
    parameter sets (PARAM_NAMES) over mover rows, each in its own model frame."""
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

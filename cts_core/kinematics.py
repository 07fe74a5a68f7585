"""Forward and inverse kinematics of the 3-DOF CTS, in the model frame.

Symbols follow the seed paper: dx, dyf, dym are the displacements of the X,
fixed-Y and mobile-Y torpedoes (D_XT, D_YFT, D_YMT); theta is the sting tip
angle; beta the support's angle, beta = asin((dym - dyf) / L) (eq. 17);
alpha = theta - beta (eq. 33), where theta is the angle really mounted: the
nominal one plus the geometry's `theta_offset_deg` (0 unless calibrated). With
s = sin(beta), c = cos(beta) and
h = L / 2 the node chain of eqs. 5-30, moved to the model frame, reduces to

    x = dx + (h - S_X) c + S_Y s - S_T cos(alpha) + (S_X + S_T - h)
    y = (dyf + dym) / 2 - S_Y c - S_X s + S_T sin(alpha) + S_Y

and is inverted exactly by beta = theta - alpha:

    dyf = y + (S_X - h) s + S_Y c - S_T sin(alpha) - S_Y
    dym = dyf + L s
    dx  = x + (S_X - h) c - S_Y s + S_T cos(alpha) - (S_X + S_T - h)

The paper's printed D_XT (its last equation) has S_X where (S_X - 150)
belongs; docs/kinematics.md shows the derivation and the check.

Every function takes scalars or numpy arrays (broadcast together). Scalars run
through `math` (a few microseconds a call, and numpy is not even imported:
cts_core/lazy_numpy.py); arrays through numpy. The formulas are written once for
both: only the functions they call (sin, sqrt, ...) come from one or the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeAlias

from .errors import KinematicsError
from .geometry import TTP_GEOMETRY, CtsGeometry

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    # The array types, for annotations only (import them under TYPE_CHECKING too).
    FloatArray: TypeAlias = npt.NDArray[np.float64]
    BoolArray: TypeAlias = npt.NDArray[np.bool_]
    IntArray: TypeAlias = npt.NDArray[np.int64]
    # A scalar or an array of values, broadcast together by every function here.
    Number: TypeAlias = float | FloatArray
    Row3: TypeAlias = tuple[Number, Number, Number]  # a row of the Jacobian
else:
    from .lazy_numpy import np
# One value per mover, in this order (dx, dyf, dym): positions, offsets or limits
# in mm (mm/s, mm/s^2). The scalar form of Movers.
Movers3 = tuple[float, float, float]
# The movers' names, in the order of every Movers3.
AXIS_NAMES = ("dx", "dyf", "dym")
# Their displacements as fields of a record (a log message, a CSV, a table): dx_mm, ...
MOVER_FIELDS_MM = tuple(f"{name}_mm" for name in AXIS_NAMES)

_DEG = math.pi / 180.0
_RAD = 180.0 / math.pi


@dataclass(frozen=True)
class Pose:
    """Position of P_M in the model frame and the model's angle of attack."""

    x_mm: Number
    y_mm: Number
    alpha_deg: Number
    beta_deg: Number


@dataclass(frozen=True)
class Movers:
    """Torpedo displacements from their zero (Y movers: mid-course)."""

    dx_mm: Number
    dyf_mm: Number
    dym_mm: Number
    beta_deg: Number


@dataclass(frozen=True)
class Nodes:
    """Every node of the chain in the model frame, for limit and collision checks.

    The pins are where the support is fixed to the fixed-Y and mobile-Y
    torpedoes; P1 is the sting attachment (mid-support), P2 the joint between
    the sting's two parts, P_M the model attachment. `mobile_rail_mm` is the
    mobile Y torpedo's X position on its rail relative to beta = 0: it slides
    towards the fixed one by L (1 - cos beta), so the value is never positive.
    """

    fixed_pin_x_mm: Number
    fixed_pin_y_mm: Number
    mobile_pin_x_mm: Number
    mobile_pin_y_mm: Number
    p1_x_mm: Number
    p1_y_mm: Number
    p2_x_mm: Number
    p2_y_mm: Number
    pm_x_mm: Number
    pm_y_mm: Number
    alpha_deg: Number
    beta_deg: Number
    mobile_rail_mm: Number


def _scalars(
    a: Number, b: Number, c: Number, d: Number
) -> tuple[float, float, float, float] | None:
    """The four values when all are plain numbers (the fast `math` path), else None."""
    if (
        isinstance(a, (int, float))
        and isinstance(b, (int, float))
        and isinstance(c, (int, float))
        and isinstance(d, (int, float))
        and not isinstance(a, bool)
        and not isinstance(b, bool)
        and not isinstance(c, bool)
        and not isinstance(d, bool)
    ):
        return a, b, c, d
    return None


def _first_bad(mask: BoolArray) -> int | None:
    if mask.ndim == 0:
        return None
    return int(np.flatnonzero(mask)[0])


def _require_finite_scalars(**values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise KinematicsError(f"{name}={value} is not a finite number")


def _require_finite_arrays(**values: FloatArray) -> None:
    # One pass over the sum is enough for the common all-finite case: any NaN or
    # infinity makes the sum non-finite. Only then look for the culprit.
    total = sum(values.values())
    if np.isfinite(total).all():
        return
    for name, value in values.items():
        bad = ~np.isfinite(np.broadcast_to(value, np.shape(total)))
        if bad.any():
            index = _first_bad(bad)
            spread = np.broadcast_to(value, bad.shape)
            shown = spread if index is None else spread.flat[index]
            raise KinematicsError(f"{name}={float(shown)} is not a finite number", index)


def _asarray(value: Any) -> FloatArray:
    return np.asarray(value, dtype=np.float64)


def forward(
    dx_mm: Number,
    dyf_mm: Number,
    dym_mm: Number,
    theta_deg: Number,
    geometry: CtsGeometry = TTP_GEOMETRY,
) -> Pose:
    """Model pose for the given torpedo displacements and sting tip angle (eqs. 33-35).

    Raises KinematicsError for non-finite input or |dym - dyf| >= L, where the
    support cannot span the torpedoes.
    """
    g = geometry
    length = g.support_length_mm
    h = g.half_support_mm
    dx: Number
    dyf: Number
    dym: Number
    theta: Number
    s: Number
    c: Number
    beta: Number
    st: Number
    ct: Number
    scalars = _scalars(dx_mm, dyf_mm, dym_mm, theta_deg)
    if scalars is not None:
        dx, dyf, dym, theta = scalars
        _require_finite_scalars(dx_mm=dx, dyf_mm=dyf, dym_mm=dym, theta_deg=theta)
        s = (dym - dyf) / length
        if not abs(s) < 1.0:
            raise KinematicsError(_reach_reason(dym - dyf, length))
        c = math.sqrt(1.0 - s * s)
        beta = math.asin(s)
        th = (theta + g.theta_offset_deg) * _DEG
        st, ct = math.sin(th), math.cos(th)
    else:
        dx, dyf, dym, theta = np.broadcast_arrays(
            *(_asarray(v) for v in (dx_mm, dyf_mm, dym_mm, theta_deg))
        )
        _require_finite_arrays(dx_mm=dx, dyf_mm=dyf, dym_mm=dym, theta_deg=theta)
        s = (dym - dyf) / length
        out = np.abs(s) >= 1.0
        if out.any():
            i = _first_bad(out)
            diff = dym - dyf
            shown = diff if i is None else np.broadcast_to(diff, out.shape).flat[i]
            raise KinematicsError(_reach_reason(float(shown), length), i)
        c = np.sqrt(1.0 - s * s)
        beta = np.arcsin(s)
        th_rad = (theta + g.theta_offset_deg) * _DEG
        st, ct = np.sin(th_rad), np.cos(th_rad)
    # alpha = theta - beta; the sum formulas avoid two more trig calls.
    cos_a = ct * c + st * s
    sin_a = st * c - ct * s
    x = dx + (h - g.sting_sx_mm) * c + g.sting_sy_mm * s - g.sting_tip_mm * cos_a
    x = x + g.model_origin_offset_x_mm
    y = 0.5 * (dyf + dym) - g.sting_sy_mm * c - g.sting_sx_mm * s
    y = y + g.sting_tip_mm * sin_a + g.model_origin_offset_y_mm
    beta_deg = beta * _RAD
    alpha_deg = theta + g.theta_offset_deg - beta_deg
    return Pose(x_mm=x, y_mm=y, alpha_deg=alpha_deg, beta_deg=beta_deg)


def inverse(
    x_mm: Number,
    y_mm: Number,
    alpha_deg: Number,
    theta_deg: Number,
    geometry: CtsGeometry = TTP_GEOMETRY,
) -> Movers:
    """Torpedo displacements that put P_M at (x, y) with angle of attack alpha.

    The exact inverse of `forward`. Raises KinematicsError for non-finite input
    or |theta - alpha| >= 90 deg, which no support angle can produce.
    """
    g = geometry
    h = g.half_support_mm
    x: Number
    y: Number
    alpha: Number
    theta: Number
    sa: Number
    ca: Number
    st: Number
    ct: Number
    scalars = _scalars(x_mm, y_mm, alpha_deg, theta_deg)
    if scalars is not None:
        x, y, alpha, theta = scalars
        _require_finite_scalars(x_mm=x, y_mm=y, alpha_deg=alpha, theta_deg=theta)
        a, th = alpha * _DEG, (theta + g.theta_offset_deg) * _DEG
        sa, ca = math.sin(a), math.cos(a)
        st, ct = math.sin(th), math.cos(th)
        if not abs(theta + g.theta_offset_deg - alpha) < 90.0:
            raise KinematicsError(_beta_reason(theta + g.theta_offset_deg - alpha))
    else:
        x, y, alpha, theta = np.broadcast_arrays(
            *(_asarray(v) for v in (x_mm, y_mm, alpha_deg, theta_deg))
        )
        _require_finite_arrays(x_mm=x, y_mm=y, alpha_deg=alpha, theta_deg=theta)
        a_rad, th_rad = alpha * _DEG, (theta + g.theta_offset_deg) * _DEG
        sa, ca = np.sin(a_rad), np.cos(a_rad)
        st, ct = np.sin(th_rad), np.cos(th_rad)
        beta_deg = theta + g.theta_offset_deg - alpha
        bad = ~(np.abs(beta_deg) < 90.0)
        if bad.any():
            i = _first_bad(bad)
            shown = beta_deg if i is None else beta_deg.flat[i]
            raise KinematicsError(_beta_reason(float(shown)), i)
    c = ct * ca + st * sa  # cos(beta), beta = theta - alpha
    s = st * ca - ct * sa  # sin(beta)
    dyf = y + (g.sting_sx_mm - h) * s + g.sting_sy_mm * c - g.sting_tip_mm * sa
    dyf = dyf - g.model_origin_offset_y_mm
    dym = dyf + g.support_length_mm * s
    dx = x + (g.sting_sx_mm - h) * c - g.sting_sy_mm * s + g.sting_tip_mm * ca
    dx = dx - g.model_origin_offset_x_mm
    return Movers(dx_mm=dx, dyf_mm=dyf, dym_mm=dym, beta_deg=theta + g.theta_offset_deg - alpha)


def nodes(
    dx_mm: Number,
    dyf_mm: Number,
    dym_mm: Number,
    theta_deg: Number,
    geometry: CtsGeometry = TTP_GEOMETRY,
) -> Nodes:
    """All nodes of the chain (eqs. 5-30) in the model frame.

    Follows the paper's construction step by step (pins, midpoint P1, P2 by
    rotating (-S_X, -S_Y) through beta, P_M along the tip at beta - theta), so
    it also serves as an independent check of the closed form in `forward`.
    """
    g = geometry
    pose = forward(dx_mm, dyf_mm, dym_mm, theta_deg, g)  # validates the input
    scalar = _scalars(dx_mm, dyf_mm, dym_mm, theta_deg) is not None
    sin, cos = (math.sin, math.cos) if scalar else (np.sin, np.cos)
    dx, dyf, dym, theta = (
        (dx_mm, dyf_mm, dym_mm, theta_deg)
        if scalar
        else np.broadcast_arrays(*(_asarray(v) for v in (dx_mm, dyf_mm, dym_mm, theta_deg)))
    )
    beta = pose.beta_deg * _DEG
    s, c = sin(beta), cos(beta)
    # Shift from the X mover's plane to the model frame.
    x0, y0 = g.pm_rest_absolute_mm
    fixed_x = dx - g.p02_offset_x_mm - g.half_support_mm - x0  # eqs. 7, 9
    fixed_y = -g.p02_offset_y_mm + dyf - y0  # eqs. 8, 10
    c_x = g.support_length_mm * c  # eq. 13
    mobile_x = fixed_x + c_x  # eq. 14
    mobile_y = -g.p02_offset_y_mm + dym - y0  # eq. 11
    p1_x = fixed_x + c_x / 2.0  # eq. 15
    p1_y = fixed_y + (mobile_y - fixed_y) / 2.0  # eq. 16
    p2_x = p1_x - g.sting_sx_mm * c + g.sting_sy_mm * s  # eq. 24
    p2_y = p1_y - g.sting_sy_mm * c - g.sting_sx_mm * s  # eq. 25
    tip = beta - (theta + g.theta_offset_deg) * _DEG
    pm_x = p2_x - g.sting_tip_mm * cos(tip)  # eq. 28
    pm_y = p2_y - g.sting_tip_mm * sin(tip)  # eq. 29
    return Nodes(
        fixed_pin_x_mm=fixed_x,
        fixed_pin_y_mm=fixed_y,
        mobile_pin_x_mm=mobile_x,
        mobile_pin_y_mm=mobile_y,
        p1_x_mm=p1_x,
        p1_y_mm=p1_y,
        p2_x_mm=p2_x,
        p2_y_mm=p2_y,
        pm_x_mm=pm_x,
        pm_y_mm=pm_y,
        alpha_deg=pose.alpha_deg,
        beta_deg=pose.beta_deg,
        mobile_rail_mm=c_x - g.support_length_mm,
    )


def jacobian(
    dx_mm: Number,
    dyf_mm: Number,
    dym_mm: Number,
    theta_deg: Number,
    geometry: CtsGeometry = TTP_GEOMETRY,
) -> FloatArray:
    """d(x_mm, y_mm, alpha_deg) / d(dx_mm, dyf_mm, dym_mm), shape (..., 3, 3).

    Used to bound pose errors from step rounding and from mover errors.
    """
    rows = jacobian_rows(dx_mm, dyf_mm, dym_mm, theta_deg, geometry)
    shape = np.shape(rows[0][1])
    jac = np.zeros((*shape, 3, 3))
    for i, row in enumerate(rows):
        for j, entry in enumerate(row):
            jac[..., i, j] = entry
    return jac


def jacobian_rows(
    dx_mm: Number,
    dyf_mm: Number,
    dym_mm: Number,
    theta_deg: Number,
    geometry: CtsGeometry = TTP_GEOMETRY,
) -> tuple[Row3, Row3, Row3]:
    """The entries of `jacobian`, row by row: floats for scalar input, else arrays."""
    g = geometry
    pose = forward(dx_mm, dyf_mm, dym_mm, theta_deg, g)  # validates the input
    scalar = _scalars(dx_mm, dyf_mm, dym_mm, theta_deg) is not None
    sin, cos, sqrt = (math.sin, math.cos, math.sqrt) if scalar else (np.sin, np.cos, np.sqrt)
    dyf, dym = (
        (dyf_mm, dym_mm)
        if scalar
        else np.broadcast_arrays(*(_asarray(v) for v in (dx_mm, dyf_mm, dym_mm, theta_deg)))[1:3]
    )
    s = (dym - dyf) / g.support_length_mm
    c = sqrt(1.0 - s * s)
    alpha = pose.alpha_deg * _DEG
    h = g.half_support_mm
    # Derivatives with respect to s = sin(beta); d(alpha)/ds = -1/c.
    dx_ds = -(h - g.sting_sx_mm) * s / c + g.sting_sy_mm - g.sting_tip_mm * sin(alpha) / c
    dy_ds = g.sting_sy_mm * s / c - g.sting_sx_mm - g.sting_tip_mm * cos(alpha) / c
    da_ds = -_RAD / c
    inv_l = 1.0 / g.support_length_mm
    zero, one = 0.0 * s, 1.0 + 0.0 * s  # shaped like s
    return (
        (one, -dx_ds * inv_l, dx_ds * inv_l),
        (zero, 0.5 - dy_ds * inv_l, 0.5 + dy_ds * inv_l),
        (zero, -da_ds * inv_l, da_ds * inv_l),
    )


def _reach_reason(diff_mm: float, length_mm: float) -> str:
    return (
        f"dym_mm - dyf_mm = {diff_mm:.3f} mm is out of the support's reach: "
        f"|dym - dyf| must be below the support length {length_mm:g} mm"
    )


def _beta_reason(beta_deg: float) -> str:
    return (
        f"theta_deg - alpha_deg = {beta_deg:.3f} deg is out of the support's reach: "
        "the support angle beta must lie strictly between -90 and 90 deg"
    )

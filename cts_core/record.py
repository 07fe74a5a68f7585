"""The numbers of a rig file's calibration record that the pose's uncertainty needs.

The record itself (when, from which logs, the residuals) is the rig file's
(`schemas.rig`, docs/rig-file.md); this is what `cts_core.uncertainty` reads of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PARAM_NAMES = (
    "support_length_mm",
    "p02_offset_x_mm",
    "p02_offset_y_mm",
    "sting_sx_mm",
    "sting_sy_mm",
    "sting_tip_mm",
    "dx_zero_mm",
    "dyf_zero_mm",
    "dym_zero_mm",
    "theta_offset_deg",
)
"""The geometry fit's parameters (cts_core.calibration), in the order of every parameter
vector there; here, where the record that names them is read without numpy."""
TILT_NAMES = ("y_zero_mm", "tilt_zero_mm")
"""The Y movers' zeros as their mean and difference (dyf's = y - tilt / 2, dym's = y + tilt
/ 2): in an instrument's own frame without a reference the mean is a translation of every
pose, the frame offset's, and only the difference (the support's tilt at zero) is seen
(cts_core.calibration.TILT_PARAMS)."""
FIT_NAMES = PARAM_NAMES + TILT_NAMES
"""Every name a fitted (or held) parameter may have."""
FRAME_NAMES = ("frame_x_mm", "frame_y_mm", "frame_rotation_deg")
"""The instrument's frame (`fit_geometry(frame=True)`): instrument = R(rotation) model +
(x, y), alpha_instrument = alpha + rotation; after PARAM_NAMES in a parameter vector."""

# One value per potentiometer (dx, dyf, dym); None for one not measured.
PerAxis = tuple[float | None, float | None, float | None]


@dataclass(frozen=True)
class GeometryCovariance:
    """The fitted geometry's covariance (mm, deg): `parameters` are names of
    `cts_core.calibration.PARAM_NAMES`, in the matrix's order."""

    parameters: tuple[str, ...]
    covariance: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        n = len(self.parameters)
        unknown = [p for p in self.parameters if p not in PARAM_NAMES]
        if unknown:
            raise ValueError(f"unknown geometry parameters {unknown}")
        c = self.covariance
        if len(c) != n or any(len(row) != n for row in c):
            raise ValueError(f"the covariance must be {n} by {n}, one row per parameter")
        if not all(math.isfinite(v) for row in c for v in row):
            raise ValueError("the covariance must be finite")
        scale = max((abs(v) for row in c for v in row), default=0.0)
        for i in range(n):
            for j in range(i):
                if abs(c[i][j] - c[j][i]) > 1e-6 * max(abs(c[i][j]), abs(c[j][i])) + 1e-12:
                    raise ValueError("the covariance must be symmetric")
        if not _semi_definite(c, 1e-9 * max(scale, 1e-300)):
            raise ValueError("the covariance must be positive semi-definite")


def _semi_definite(c: tuple[tuple[float, ...], ...], tolerance: float) -> bool:
    """Whether a small symmetric matrix is positive semi-definite: a Cholesky factorisation
    of it with 1e-6 of its diagonal added (a singular covariance, as one whose parameters
    move together, is so only to its rounding), every pivot above -tolerance. Pure Python,
    so that a rig file with a calibration record loads without numpy."""
    n = len(c)
    lower = [[0.0] * n for _ in range(n)]
    for j in range(n):
        pivot = c[j][j] * (1.0 + 1e-6) - sum(lower[j][k] ** 2 for k in range(j))
        if pivot < -tolerance:
            return False
        lower[j][j] = math.sqrt(max(pivot, 0.0))
        for i in range(j + 1, n):
            rest = c[i][j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            if lower[j][j] > 0.0:
                lower[i][j] = rest / lower[j][j]
            elif abs(rest) > tolerance:
                return False  # a zero pivot with a column that is not: indefinite
    return True


@dataclass(frozen=True)
class Calibration:
    """What the rig file's calibration record says that the uncertainty needs.

    `pot_noise_counts`: one sample's sigma per potentiometer (None: none measured, or
    None for one);
    `pot_inl_counts`: the straight line's INL per potentiometer where no table corrects
    it; `geometry`: the covariance of the fitted geometry (None: the geometry is
    ASSUMED); `origin_measured`: False when the geometry fit could not see the movers'
    absolute zero (an instrument in a frame of its own: cts calibrate geometry).
    """

    pot_noise_counts: PerAxis | None = None
    pot_inl_counts: PerAxis | None = None
    geometry: GeometryCovariance | None = None
    origin_measured: bool = True

    @property
    def pots_measured(self) -> bool:
        noise = self.pot_noise_counts
        return noise is not None and all(v is not None for v in noise)

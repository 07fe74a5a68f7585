"""The numbers of a rig file's calibration record that the pose's uncertainty needs.

The record itself (when, from which logs, the residuals) is the rig file's
(`schemas.rig`, docs/rig-file.md); this is what `cts_core.uncertainty` reads of it.
"""

from __future__ import annotations

from dataclasses import dataclass

# One value per potentiometer (dx, dyf, dym); None for one not measured.
PerAxis = tuple[float | None, float | None, float | None]


@dataclass(frozen=True)
class GeometryCovariance:
    """The fitted geometry's covariance (mm, deg): `parameters` are names of
    `cts_core.calibration.PARAM_NAMES`, in the matrix's order."""

    parameters: tuple[str, ...]
    covariance: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        import numpy as np  # on first use: `cts ik` loads no numpy (cts_core.lazy_numpy)

        from .calibration import PARAM_NAMES

        n = len(self.parameters)
        unknown = [p for p in self.parameters if p not in PARAM_NAMES]
        if unknown:
            raise ValueError(f"unknown geometry parameters {unknown}")
        if len(self.covariance) != n or any(len(row) != n for row in self.covariance):
            raise ValueError(f"the covariance must be {n} by {n}, one row per parameter")
        c = np.array(self.covariance, dtype=np.float64)
        if not np.all(np.isfinite(c)) or not np.allclose(c, c.T, rtol=1e-6, atol=1e-12):
            raise ValueError("the covariance must be finite and symmetric")
        if n and np.min(np.linalg.eigvalsh((c + c.T) / 2.0)) < -1e-9 * max(1.0, np.max(c)):
            raise ValueError("the covariance must be positive semi-definite")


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

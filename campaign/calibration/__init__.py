"""Calibration: measuring what the rig file only assumes (docs/calibration.md).

What the other rooms use, by name (each imported when first asked for):
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from campaign._exports import lazy_exports

EXPORTS = {
    "PotsRequest": "pots",
    "calibrate_pots": "pots",
    "GeometryRequest": "geometry",
    "calibrate_geometry": "geometry",
    "PlanRequest": "geometry",
    "plan_geometry": "geometry",
}
__getattr__ = lazy_exports(__name__, EXPORTS)
__all__ = sorted(EXPORTS)

if TYPE_CHECKING:
    from campaign.calibration.geometry import (
        GeometryRequest,
        PlanRequest,
        calibrate_geometry,
        plan_geometry,
    )
    from campaign.calibration.pots import PotsRequest, calibrate_pots

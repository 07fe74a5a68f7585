"""Calibration: measuring what the rig file only assumes (docs/calibration.md).

What the other rooms use is this room's face: the imports below, each name
imported when it is first asked for (campaign/_exports.py). To add a name, add its line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from campaign.calibration.geometry import GeometryRefused as GeometryRefused
    from campaign.calibration.geometry import GeometryRequest as GeometryRequest
    from campaign.calibration.geometry import PlanRequest as PlanRequest
    from campaign.calibration.geometry import Reference as Reference
    from campaign.calibration.geometry import calibrate_geometry as calibrate_geometry
    from campaign.calibration.geometry import geometry_report as geometry_report
    from campaign.calibration.geometry import plan_geometry as plan_geometry
    from campaign.calibration.geometry import print_plan as print_plan
    from campaign.calibration.pots import PotsRequest as PotsRequest
    from campaign.calibration.pots import calibrate_pots as calibrate_pots
    from campaign.calibration.pots import report_rows as report_rows
else:
    from campaign._exports import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, __file__)

"""Hand-built collision scenes where the answers are known (shared by the collision tests)."""

from __future__ import annotations

import numpy as np

from cts_core.geometry import TTP_GEOMETRY
from cts_core.kinematics import inverse
from cts_core.scene import (
    AccessHole,
    CollisionModel,
    FixedBody,
    SectionWalls,
    StingShape,
    build_scene,
)
from cts_core.shapes import PolygonOutline

CEILING_Y_MM = 250.0

# A box store in its body frame: x from -100 (nose end) to 20, y +-10.
BOX_STORE = PolygonOutline(((-100.0, -10.0), (20.0, -10.0), (20.0, 10.0), (-100.0, 10.0)))


def square(x0: float, y0: float, side: float) -> PolygonOutline:
    return PolygonOutline(((x0, y0), (x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side)))


def scene(floor_y_mm=-200.0, parent=(), store=BOX_STORE, margin_mm=3.0, shift_x_mm=0.0):
    """A scene with the ttp sting, the upper wall at y = 250 with a wide access hole."""
    model = CollisionModel(
        margin_mm=margin_mm,
        section=SectionWalls(
            floor_y_mm=floor_y_mm,
            height_mm=CEILING_Y_MM - floor_y_mm,
            upstream_x_mm=-400.0 + shift_x_mm,
            length_mm=850.0,
            upper_wall_thickness_mm=20.0,
        ),
        access_hole=AccessHole(100.0 + shift_x_mm, 900.0 + shift_x_mm),
        sting=StingShape(16.0, 12.0),
        store=store,
        parent=tuple(FixedBody(f"parent {i}", s) for i, s in enumerate(parent)),
    )
    return build_scene(model, TTP_GEOMETRY)


def movers(x_mm, y_mm, alpha_deg, theta_deg=0.0) -> np.ndarray:
    """Mover vectors (N, 3) for poses."""
    m = inverse(
        np.atleast_1d(np.asarray(x_mm, dtype=float)),
        np.atleast_1d(np.asarray(y_mm, dtype=float)),
        np.atleast_1d(np.asarray(alpha_deg, dtype=float)),
        theta_deg,
    )
    return np.column_stack((m.dx_mm, m.dyf_mm, m.dym_mm))

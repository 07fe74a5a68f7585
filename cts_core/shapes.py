"""Plane shapes of the collision envelope, as the polygons the checks use.

Everything is in the pitch plane, millimetres, arrays of points with a last
axis of length 2 (x, y). The distances between the shapes are computed in
`cts_core.clearance`.

Outlines that are curved (an ogive nose) become polygons whose chords lie
inside the true curve. Each compiled `Outline` therefore carries
`tolerance_mm`, the largest gap between a chord and its arc (the sagitta);
the checks treat the outline as the polygon grown by that much, which
contains the true body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from .kinematics import BoolArray, FloatArray
else:
    from .lazy_numpy import np


@dataclass(frozen=True)
class BodyOfRevolution:
    """A tangent-ogive nose on a cylinder with a flat base, nose pointing upstream (-X).

    Placed in its owner's frame: the nose tip at (nose_x_mm, axis_y_mm), the
    base at nose_x_mm + length_mm. nose_length_mm is 0 (a flat front) or at
    least the radius (a tangent ogive needs it).
    """

    nose_x_mm: float
    length_mm: float
    nose_length_mm: float
    diameter_mm: float
    axis_y_mm: float = 0.0

    def __post_init__(self) -> None:
        values = (self.nose_x_mm, self.length_mm, self.nose_length_mm, self.diameter_mm)
        if not all(math.isfinite(v) for v in (*values, self.axis_y_mm)):
            raise ValueError("body of revolution: every value must be finite")
        if self.length_mm <= 0 or self.diameter_mm <= 0:
            raise ValueError("body of revolution: length_mm and diameter_mm must be positive")
        radius = self.diameter_mm / 2.0
        if not (self.nose_length_mm == 0 or radius <= self.nose_length_mm <= self.length_mm):
            raise ValueError(
                f"body of revolution: nose_length_mm={self.nose_length_mm:g} must be 0 or "
                f"between the radius ({radius:g}) and the length ({self.length_mm:g})"
            )


@dataclass(frozen=True)
class PolygonOutline:
    """A simple polygon given by its vertices, in its owner's frame."""

    vertices_mm: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        # In plain Python: a rig file's polygons are checked as it loads, before (and
        # without) any numpy.
        if len(self.vertices_mm) < 3:
            raise ValueError("polygon: at least 3 vertices are needed")
        pairs = all(isinstance(p, tuple | list) and len(p) == 2 for p in self.vertices_mm)
        if not pairs or not all(math.isfinite(c) for p in self.vertices_mm for c in p):
            raise ValueError("polygon: vertices must be finite [x, y] pairs")
        if abs(_signed_area(self.vertices_mm)) <= 1e-9:
            raise ValueError("polygon: the vertices enclose no area")


Shape = BodyOfRevolution | PolygonOutline


@dataclass(frozen=True, eq=False)
class Outline:
    """A closed polygon ready for the checks.

    Edge i runs from vertex i to vertex i + 1 (the last back to the first);
    `edge_regions` and `vertex_regions` name the part of the body each lies on
    ("nose", "body", "base"), for reasons a person reads.
    """

    vertices_mm: FloatArray
    edge_regions: tuple[str, ...]
    vertex_regions: tuple[str, ...]
    tolerance_mm: float


def _signed_area(vertices: tuple[tuple[float, float], ...]) -> float:
    """The shoelace formula: positive counter-clockwise."""
    following = (*vertices[1:], vertices[0])
    edges = zip(vertices, following, strict=True)
    return 0.5 * math.fsum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in edges)


def outline_of(shape: Shape, nose_segments: int = 8) -> Outline:
    """The polygon of a shape, with the region of every edge and its chord tolerance."""
    if isinstance(shape, PolygonOutline):
        v = np.asarray(shape.vertices_mm, dtype=np.float64)
        n = len(v)
        return Outline(v, ("outline",) * n, ("outline",) * n, 0.0)
    return _revolution_outline(shape, nose_segments)


def _revolution_outline(b: BodyOfRevolution, n: int) -> Outline:
    r = b.diameter_mm / 2.0
    tip_x, base_x, y0 = b.nose_x_mm, b.nose_x_mm + b.length_mm, b.axis_y_mm
    if b.nose_length_mm == 0:  # flat front
        v = [(tip_x, y0 + r), (base_x, y0 + r), (base_x, y0 - r), (tip_x, y0 - r)]
        return Outline(
            np.asarray(v), ("body", "base", "body", "nose"), ("nose", "base", "base", "nose"), 0.0
        )
    # Tangent ogive: a circular arc of radius rho through the tip, tangent to
    # the cylinder at the shoulder. Equal angle steps give chords of equal
    # sagitta rho (1 - cos(step / 2)): the tolerance of the polygon.
    ln = b.nose_length_mm
    rho = (r * r + ln * ln) / (2.0 * r)
    cx, cy = tip_x + ln, y0 + r - rho  # arc centre
    psi_tip = math.atan2(y0 - cy, tip_x - cx)
    psi = np.linspace(psi_tip, math.pi / 2.0, n + 1)
    xs, ys = cx + rho * np.cos(psi), cy + rho * np.sin(psi)
    xs[0], ys[0], xs[-1], ys[-1] = tip_x, y0, tip_x + ln, y0 + r  # exact ends
    tolerance = rho * (1.0 - math.cos((math.pi / 2.0 - psi_tip) / n / 2.0))
    # Upper side from the tip to the shoulder, the base, then the lower side
    # back towards the tip (mirror image; the tip is not repeated).
    upper = list(zip(xs.tolist(), ys.tolist(), strict=True))
    lower = [(x, 2.0 * y0 - y) for x, y in reversed(upper[1:])]
    has_body = b.length_mm > ln
    base = [(base_x, y0 + r), (base_x, y0 - r)] if has_body else []
    vertices = [*upper, *base, *lower]
    regions = ["nose"] + ["body"] * n + ["base"] * len(base) + ["body"] + ["nose"] * (n - 1)
    if has_body:
        edges = ["nose"] * n + ["body", "base", "body"] + ["nose"] * n
    else:  # all nose: the shoulders are the base corners
        edges = ["nose"] * n + ["base"] + ["nose"] * n
    return Outline(np.asarray(vertices), tuple(edges), tuple(regions), tolerance)


def points_in_polygon(p: FloatArray, polygon: FloatArray) -> BoolArray:
    """True where points p (..., 2) lie strictly inside the closed polygon (J, 2): even-odd rule."""
    px, py = p[..., 0][..., None], p[..., 1][..., None]
    ax, ay = polygon[:, 0], polygon[:, 1]
    # Each vertex's successor (np.roll(a, -1), without its cost on a few vertices).
    bx, by = np.concatenate((ax[1:], ax[:1])), np.concatenate((ay[1:], ay[:1]))
    straddles = (ay > py) != (by > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = ax + (py - ay) * (bx - ax) / (by - ay)
    hits = straddles & (px < x_at)
    inside: BoolArray = (np.count_nonzero(hits, axis=-1) % 2) == 1
    return inside
